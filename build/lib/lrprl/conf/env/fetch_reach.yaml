name: fetch_reach          # lrprl/FetchReachJoint-v0: 7 joint torques, 50-step episodes from the tucked pose
max_episode_steps: null
gravity_compensation: false  # true: MuJoCo gravcomp on the arm (not in the paper)
include_rootx: false         # locomotion robots only

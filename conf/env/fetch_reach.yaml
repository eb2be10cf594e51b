name: fetch_reach          # lrprl/FetchReachJoint-v0: 7 joint torques, 50-step episodes
max_episode_steps: null
gravity_compensation: false  # true: MuJoCo gravcomp on the arm (not in the paper)

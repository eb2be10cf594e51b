name: walker2d
max_episode_steps: null   # Walker2d-v5's 1000; the authors' MLP ablations used 200
gravity_compensation: false  # fetch_reach only
include_rootx: false      # true: the torso also observes rootx (the authors' 18-dim observation)

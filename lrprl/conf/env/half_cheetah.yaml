name: half_cheetah       # HalfCheetah-v5: torso and two legs of 3 links (6 joints)
max_episode_steps: null  # HalfCheetah-v5's 1000
gravity_compensation: false  # fetch_reach only
include_rootx: false     # true: the torso also observes rootx

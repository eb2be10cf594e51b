name: hopper             # Hopper-v5: torso, thigh, leg, foot (3 joints)
max_episode_steps: null  # Hopper-v5's 1000
gravity_compensation: false  # fetch_reach only
include_rootx: false     # true: the torso also observes rootx

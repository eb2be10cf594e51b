name: ant                # Ant-v5 without contact forces: the torso (free joint), 4 hips, 4 ankles (8 joints)
max_episode_steps: null  # Ant-v5's 1000
gravity_compensation: false  # fetch_reach only
include_rootx: false     # true: the torso also observes its x and y

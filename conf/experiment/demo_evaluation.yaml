# @package _global_
# make run, step 3: small MLP agents, standard + every occlusion + every blocking, 2 seeds
# (32 runs) on FetchReachJoint with gravity compensation.
defaults:
  - override /env: fetch_reach
  - override /net: mlp
  - override /budget: demo

sweep_name: demo_evaluation
env:
  gravity_compensation: true
net:
  mlp_hidden: [64, 64]
sac:
  batch_size: 128
progress: false
hydra:
  sweeper:
    params:
      seed: range(2)
      setting: standard,occlude:shoulder_pan,occlude:shoulder_lift,occlude:upperarm_roll,occlude:elbow_flex,occlude:forearm_roll,occlude:wrist_flex,occlude:wrist_roll,occlude:goal,block:shoulder_pan,block:shoulder_lift,block:upperarm_roll,block:elbow_flex,block:forearm_roll,block:wrist_flex,block:wrist_roll

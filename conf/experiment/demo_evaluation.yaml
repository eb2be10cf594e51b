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
      setting: ${lrprl.all_settings:${env.name}}   # standard + every occlusion + every blocking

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
ensemble:
  size: 2   # both seeds of a setting in one job: 3 min 22 s for the sweep vs 3 min 50 s one per job
hydra:
  sweeper:
    params:
      seed: ${lrprl.seed_starts:2,${ensemble.size}}   # 2 seeds, ensemble.size per job
      setting: ${lrprl.all_settings:${env.name}}   # standard + every occlusion + every blocking

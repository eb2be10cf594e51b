# @package _global_
# make run, step 1: small GN agents on FetchReachJoint with gravity compensation (the setting in
# which a few thousand frames visibly learn), 2 seeds, relevance logged at every evaluation.
defaults:
  - override /env: fetch_reach
  - override /net: gn
  - override /budget: demo

sweep_name: demo_explanation
env:
  gravity_compensation: true
net:
  gn_hidden: [64, 32]
sac:
  batch_size: 128
progress: false
explain_during_training: true
hydra:
  sweeper:
    params:
      seed: ${lrprl.seed_starts:2,${ensemble.size}}   # 2 seeds, ensemble.size per job

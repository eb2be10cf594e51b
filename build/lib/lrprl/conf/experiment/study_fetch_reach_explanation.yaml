# @package _global_
# make study-fetch-reach-laptop, step 1 (#12, docs/results/fetch_reach_laptop/): the paper's FetchReach
# explanation phase at laptop scale. GN-SAC on FetchReachJoint with gravity compensation (the
# documented variant: without it no agent beat holding still in 60k frames), 3 seeds trained as
# one ensemble, relevance logged at every evaluation. Narrower than the paper (GN 256/128, Q head
# 256-256) so that the study fits 2 hours on 2 cores: GN 32/16, Q head 64-64.
defaults:
  - override /env: fetch_reach
  - override /net: gn
  - override /budget: reduced

sweep_name: study_fetch_reach_explanation
env:
  gravity_compensation: true
net:
  gn_hidden: [32, 16]
  mlp_hidden: [64, 64]   # the Q head after the GN's 64-d global
budget:
  total_frames: 30000   # what fits 2 hours beside the evaluation phase (docs/results/fetch_reach_laptop/)
  init_random_frames: 2000
  eval_every: 2000
  eval_episodes: 10
  checkpoint_every: 10000
  final_k: 3
progress: false
explain_during_training: true
ensemble:
  size: 3
hydra:
  sweeper:
    params:
      seed: ${lrprl.seed_starts:3,${ensemble.size}}   # 3 seeds, ensemble.size per job

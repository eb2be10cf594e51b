# @package _global_
# Paper §4.1, FetchReach (joint torques): GN-SAC, 10 seeds, the authors' 1.5M frames; then
#   lrprl-explain runs=[multirun/fetch_reach_explanation] episodes=20
defaults:
  - override /env: fetch_reach
  - override /net: gn
  - override /budget: paper

sweep_name: fetch_reach_explanation
explain_during_training: true
hydra:
  sweeper:
    params:
      seed: ${lrprl.seed_starts:10,${ensemble.size}}   # 10 seeds, ensemble.size per job

# @package _global_
# HalfCheetah-v5 (the authors' code ran it beyond the paper's two robots): GN-SAC on the standard env,
# 10 seeds, relevance logged at every evaluation; then
#   lrprl-explain runs=[multirun/half_cheetah_explanation] episodes=20
# Budget: the 1M frames of Walker2d (budget=walker2d_paper); add budget=reduced for a laptop run.
defaults:
  - override /env: half_cheetah
  - override /net: gn
  - override /budget: walker2d_paper

sweep_name: half_cheetah_explanation
explain_during_training: true
hydra:
  sweeper:
    params:
      seed: ${lrprl.seed_starts:10,${ensemble.size}}   # 10 seeds, ensemble.size per job

# @package _global_
# Paper §4.1, Walker2d: GN-SAC on the standard env, 10 seeds; then
#   lrprl-explain runs=[multirun/walker2d_explanation] episodes=20
# Budget: budget=walker2d_paper (1M frames, our choice: the paper gives no Walker2d length;
# the authors' graph runs used 1000-step episodes). Add budget=reduced for a laptop-sized run.
defaults:
  - override /env: walker2d
  - override /net: gn
  - override /budget: walker2d_paper

sweep_name: walker2d_explanation
explain_during_training: true
hydra:
  sweeper:
    params:
      seed: ${lrprl.seed_starts:10,${ensemble.size}}   # 10 seeds, ensemble.size per job

# @package _global_
# make study-walker2d-explain (docs/results/walker2d_recipe/): the paper's Walker2d explanation
# phase with the recipe's agents. MLP-SAC 256-256 (LRP explains any policy of the tool; a GN
# does not train to walk within a phase on 2 cores: the recipe's README), initial temperature
# 0.2, 1000-step episodes, 300k frames, 3 seeds as one pack on one thread; the committed agents
# (docs/results/walker2d_recipe/mlp256/) are these runs' result.json and actor.pt.
defaults:
  - override /env: walker2d
  - override /net: mlp
  - override /budget: reduced

sweep_name: converged_walker2d_explanation
sac:
  alpha_init: 0.2
budget:
  total_frames: 300000
  init_random_frames: 5000
  eval_every: 10000
  eval_episodes: 5
  checkpoint_every: 25000
  final_k: 3
progress: false
torch_threads: 1
ensemble:
  size: 3
hydra:
  sweeper:
    params:
      seed: ${lrprl.seed_starts:3,${ensemble.size}}   # 3 seeds in one pack

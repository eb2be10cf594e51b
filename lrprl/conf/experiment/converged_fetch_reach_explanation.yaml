# @package _global_
# make study-fetch-reach-explain (#19, docs/results/fetch_reach_recipe/): the paper's FetchReach
# explanation phase with agents that reach the goal. GN-SAC (GN 64/32, Q head 256-256) with the
# recipe (initial temperature 0.05, discount 0.95) on FetchReachJoint with gravity compensation,
# 10 seeds (the paper's count) in 2 ensembles of 5; the committed agents
# (docs/results/fetch_reach_recipe/gn/) are these runs' result.json and actor.pt (trained as packs
# of 3, 4 and 3 seeds: a pack member is its lone run, so any packing gives the same agents).
defaults:
  - override /env: fetch_reach
  - override /net: gn
  - override /budget: reduced

sweep_name: converged_fetch_reach_explanation
env:
  gravity_compensation: true
net:
  gn_hidden: [64, 32]
sac:
  alpha_init: 0.05
  gamma: 0.95
budget:
  total_frames: 45000   # success 0.86 over 3 seeds (the recipe's curves)
  init_random_frames: 2000
  eval_every: 3000
  eval_episodes: 10
  checkpoint_every: 5000
  final_k: 3
progress: false
torch_threads: 1   # as the committed agents were trained (one thread each job)
ensemble:
  size: 5
hydra:
  sweeper:
    params:
      seed: ${lrprl.seed_starts:10,${ensemble.size}}   # 10 seeds, ensemble.size per job

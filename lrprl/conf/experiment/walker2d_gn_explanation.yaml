# @package _global_
# make study-walker2d-gn (docs/results/walker2d_recipe/): GN-SAC on Walker2d as far as a sitting
# takes it. A GN 64/32 pack of 3 trains at ~10 frames/s per member on 2 threads here, so 300k
# frames (what the MLP 256-256 agents needed to walk) would be ~8 h; this trains 35k (~1 h on 2
# cores) with the explanation phase's other settings (α₀ 0.2, 1000-step episodes). The committed
# GN agents (docs/results/walker2d_recipe/gn64/) are these runs' result.json and actor.pt: GN
# agents that do not walk yet, explained as what they are.
defaults:
  - override /env: walker2d
  - override /net: gn
  - override /budget: reduced

sweep_name: walker2d_gn_explanation
net:
  gn_hidden: [64, 32]
sac:
  alpha_init: 0.2
budget:
  total_frames: 35000
  init_random_frames: 5000
  eval_every: 5000
  eval_episodes: 5
  checkpoint_every: 5000
  final_k: 3
progress: false
torch_threads: 2   # the pack on both cores (the GN update is compute-bound)
ensemble:
  size: 3
hydra:
  sweeper:
    params:
      seed: ${lrprl.seed_starts:3,${ensemble.size}}   # 3 seeds in one pack

# @package _global_
# make study-walker2d-gn-walk (docs/results/walker2d_gn_walk/): RL curves that choose the GN which
# walks. The variant the behaviour-cloning screen ranked first (bench/gn_capacity_screen.py): the
# full GN block (φe([e, v_s, v_r, u]), φv([v, ρin, ρout, u])), 3 blocks of 64, the paper's global
# readout, with the MLP 256-256 critic (a labelled choice: a GN critic triples the update's cost,
# 7.5 against 19 updates/s on one thread here). The walking MLP agents' recipe otherwise (α₀ 0.2,
# 1000-step episodes, 5k random frames, evaluation every 10k). Other variants: override net.*
# and sweep_name. Runs longer than a sitting resume bit for bit from their checkpoints.
defaults:
  - override /env: walker2d
  - override /net: gn
  - override /budget: reduced

sweep_name: walker2d_gn_walk
net:
  gn_hidden: [64, 64, 64]
  gn_block: full
  gn_readout: global
  critic: mlp
  mlp_hidden: [256, 256]
sac:
  alpha_init: 0.2
budget:
  total_frames: 300000
  init_random_frames: 5000
  eval_every: 10000
  eval_episodes: 5
  checkpoint_every: 10000
  final_k: 3
progress: false
torch_threads: 1
hydra:
  sweeper:
    params:
      seed: 0,1,2

# @package _global_
# make study-fetch-reach-evaluate (#19, docs/results/fetch_reach_recipe/): the paper's FetchReach
# evaluation phase with agents that reach the goal. MLP-SAC 64-64 with the recipe (initial
# temperature 0.05, discount 0.95) on FetchReachJoint with gravity compensation, standard + 8
# occlusions + 7 blockings x 10 seeds (the paper's count) = 160 runs, packed into 6 jobs of one
# network shape and 5 seeds each (standard + the 7 blockings: 40 members; the 7 joint occlusions:
# 35; the goal occlusion: 5; seeds 0-4, then 5-9).
defaults:
  - override /env: fetch_reach
  - override /net: mlp
  - override /budget: reduced

sweep_name: converged_fetch_reach_evaluation
env:
  gravity_compensation: true
net:
  mlp_hidden: [64, 64]
sac:
  alpha_init: 0.05
  gamma: 0.95
budget:
  total_frames: 45000   # the standard agents' success is ~0.9 from 27k on (the recipe's curves)
  init_random_frames: 2000
  eval_every: 3000
  eval_episodes: 10
  checkpoint_every: 5000
  final_k: 3
progress: false
setting: ${ensemble.settings.0}   # names the job's directory; each member gets its own
ensemble:
  size: 5
hydra:
  sweeper:
    params:
      seed: ${lrprl.seed_starts:10,${ensemble.size}}   # 10 seeds, ensemble.size per job
      ensemble.settings: ${lrprl.setting_packs:${env.name},${net.kind}}   # 3 packs, one shape each

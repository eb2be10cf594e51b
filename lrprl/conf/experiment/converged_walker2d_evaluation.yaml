# @package _global_
# make study-walker2d-evaluate-a, -b (docs/results/walker2d_recipe/): the paper's Walker2d
# evaluation phase. MLP-SAC 64-64, initial temperature 0.2, on the authors' 200-step episodes
# (their MLP ablations), 100k frames (the recipe's candidate 3: its 3 seeds' curve is level from
# ~80k), standard + 7 occlusions + 6 blockings x 5 seeds = 70 runs, packed into jobs of one
# network shape (standard + the 6 blockings; the 6 joint occlusions; the torso occlusion).
# Phase a trains seeds 0-2 (hydra.sweeper.params.seed=0 ensemble.size=3), phase b seeds 3-4
# (seed=3 ensemble.size=2): a run's config is the same in either packing.
defaults:
  - override /env: walker2d
  - override /net: mlp
  - override /budget: reduced

sweep_name: converged_walker2d_evaluation
env:
  max_episode_steps: 200
net:
  mlp_hidden: [64, 64]
sac:
  alpha_init: 0.2
budget:
  total_frames: 100000
  init_random_frames: 5000
  eval_every: 10000
  eval_episodes: 5
  checkpoint_every: 25000
  final_k: 3
progress: false
torch_threads: 1
setting: ${ensemble.settings.0}   # names the job's directory; each member gets its own
ensemble:
  size: 5
hydra:
  sweeper:
    params:
      seed: ${lrprl.seed_starts:5,${ensemble.size}}   # 5 seeds, ensemble.size per job
      ensemble.settings: ${lrprl.setting_packs:${env.name},${net.kind}}   # 3 packs, one shape each

# @package _global_
# make study-fetch-reach-adapt (docs/results/fetch_reach_recipe/adaptation/): fault adaptation from
# the converged agents. The standard MLP-SAC 64-64 agents of converged_fetch_reach_evaluation, seeds
# 5-9 (their final checkpoints: `make study-fetch-reach-evaluate` trains them, and keeps them), each
# get one of the paper's critical joints broken — elbow_flex, wrist_flex, forearm_roll — locked where
# it stands (lock) or at 0 (lock_at_zero, as the authors), and train on under the fault for the
# recipe's 45k frames: 3 joints x 2 modes x 5 seeds = 30 runs in 2 jobs of 15 members. Relevance is
# logged at every evaluation, the first (frame 0) being the old policy on the broken robot.
# The comparison, the same fault learnt from scratch with the same budget and seeds, is not trained
# again: it is the evaluation's blocking run of that joint, mode and seed (runs/ and lock_at_zero/),
# the same config but for init_from (tests/test_study.py), and logging relevance while training
# changes no number of a run.
defaults:
  - override /env: fetch_reach
  - override /net: mlp
  - override /budget: reduced

sweep_name: converged_fetch_reach_adaptation
env:
  gravity_compensation: true
net:
  mlp_hidden: [64, 64]
sac:
  alpha_init: 0.05
  gamma: 0.95
budget:
  total_frames: 45000
  init_random_frames: 2000
  eval_every: 3000
  eval_episodes: 10
  checkpoint_every: 5000
  final_k: 3
progress: false
torch_threads: 1
explain_during_training: true
init_from: multirun/converged_fetch_reach_evaluation   # its standard run of the same seed
init_buffer: empty   # the old transitions follow the old dynamics
setting: ${ensemble.settings.0}   # names the job's directory; each member gets its own
ensemble:
  size: 5
  settings: [block:elbow_flex, block:wrist_flex, block:forearm_roll]
hydra:
  sweep:
    subdir: ${lrprl.run_dir:adaptation}
  sweeper:
    params:
      seed: 5   # seeds 5-9: the sources with checkpoints
      ablation.mode: lock,lock_at_zero

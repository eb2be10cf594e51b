# @package _global_
# HalfCheetah-v5: MLP-SAC, standard + one occlusion per entity (7) + one blocking per joint (6)
# = 14 settings x 30 seeds, 200-step episodes (as the authors' Walker2d MLP ablations).
#   lrprl-train -m +experiment=half_cheetah_evaluation [hydra/launcher=local|slurm] [budget=reduced]
#   lrprl-report sweeps=[multirun/half_cheetah_evaluation] relevance=multirun/half_cheetah_explanation/explain/relevance.json
defaults:
  - override /env: half_cheetah
  - override /net: mlp
  - override /budget: walker2d_paper

sweep_name: half_cheetah_evaluation
env:
  max_episode_steps: 200
ensemble:
  size: 10   # seeds trained together per job (lrprl.sac; 1 = one process per run)
hydra:
  sweeper:
    params:
      seed: ${lrprl.seed_starts:30,${ensemble.size}}   # 30 seeds, ensemble.size per job
      setting: ${lrprl.all_settings:${env.name}}   # standard + every occlusion + every blocking

# @package _global_
# Paper §4.2, Walker2d: MLP-SAC, standard + one occlusion per entity (7) + one blocking per
# joint (6) = 14 settings x 30 seeds = 420 runs, 200-step episodes (the authors' MLP ablations).
#   lrprl-train -m +experiment=walker2d_evaluation [hydra/launcher=local|slurm] [budget=reduced]
#   lrprl-report sweeps=[multirun/walker2d_evaluation] relevance=multirun/walker2d_explanation/explain/relevance.json
defaults:
  - override /env: walker2d
  - override /net: mlp
  - override /budget: walker2d_paper

sweep_name: walker2d_evaluation
env:
  max_episode_steps: 200
ensemble:
  size: 10   # seeds trained together per job (lrprl.sac; 1 = one process per run)
hydra:
  sweeper:
    params:
      seed: ${lrprl.seed_starts:30,${ensemble.size}}   # 30 seeds, ensemble.size per job
      setting: ${lrprl.all_settings:${env.name}}   # standard + every occlusion + every blocking

# @package _global_
# Paper §4.2, FetchReach: MLP-SAC, standard + one occlusion per entity (8) + one blocking per
# joint (7) = 16 settings x 10 seeds = 160 runs, 1.5M frames each (budget=reduced for a quick look).
defaults:
  - override /env: fetch_reach
  - override /net: mlp
  - override /budget: paper

sweep_name: fetch_reach_evaluation
ensemble:
  size: 10   # seeds trained together per job (lrprl.sac; 1 = one process per run)
hydra:
  sweeper:
    params:
      seed: ${lrprl.seed_starts:10,${ensemble.size}}   # 10 seeds, ensemble.size per job
      setting: ${lrprl.all_settings:${env.name}}   # standard + every occlusion + every blocking

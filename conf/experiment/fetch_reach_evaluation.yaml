# @package _global_
# Paper §4.2, FetchReach: MLP-SAC, standard + one occlusion per entity (8) + one blocking per
# joint (7) = 16 settings x 10 seeds = 160 runs, 1.5M frames each (budget=reduced for a quick look).
defaults:
  - override /env: fetch_reach
  - override /net: mlp
  - override /budget: paper

sweep_name: fetch_reach_evaluation
hydra:
  sweeper:
    params:
      seed: range(10)
      setting: ${lrprl.all_settings:${env.name}}   # standard + every occlusion + every blocking

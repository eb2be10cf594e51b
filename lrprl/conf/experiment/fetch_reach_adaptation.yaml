# @package _global_
# Fault adaptation (paper §1, §5), FetchReachJoint: every actuated joint in turn is broken (blocked) in
# the standard GN agents of fetch_reach_explanation (run that first; `make adaptation-fetch-reach` does,
# reusing finished agents) and they train on under the fault (adapted/); the same fault learnt
# from scratch with the same budget is the comparison (scratch/). Relevance is logged at every
# evaluation, the first one (frame 0) being the old policy on the broken robot.
#   lrprl-train -m +experiment=fetch_reach_adaptation [budget=reduced] [hydra/launcher=local|slurm]
#   lrprl-report sweeps=[multirun/fetch_reach_adaptation] relevance=multirun/fetch_reach_explanation/explain/relevance.json
defaults:
  - override /env: fetch_reach
  - override /net: gn
  - override /budget: adaptation

sweep_name: fetch_reach_adaptation
explain_during_training: true
init_buffer: empty   # the old transitions follow the old dynamics
hydra:
  sweep:
    subdir: ${lrprl.run_dir:adaptation}
  sweeper:
    params:
      seed: ${lrprl.seed_starts:10,${ensemble.size}}   # 10 seeds, ensemble.size per job
      setting: ${lrprl.all_settings:${env.name},block}   # every blocking
      init_from: multirun/fetch_reach_explanation,null          # adapted | scratch

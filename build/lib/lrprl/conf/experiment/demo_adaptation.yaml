# @package _global_
# make adaptation-demo: the demo GN agents (demo_explanation) with shoulder_lift broken, adapted
# for a few thousand frames, against the same fault learnt from scratch; 2 seeds.
defaults:
  - override /env: fetch_reach
  - override /net: gn
  - override /budget: demo

sweep_name: demo_adaptation
env:
  gravity_compensation: true
net:
  gn_hidden: [64, 32]
sac:
  batch_size: 128
progress: false
explain_during_training: true
budget:
  total_frames: 3000
hydra:
  sweep:
    subdir: ${lrprl.run_dir:adaptation}
  sweeper:
    params:
      seed: ${lrprl.seed_starts:2,${ensemble.size}}   # 2 seeds, ensemble.size per job
      setting: block:shoulder_lift,block:elbow_flex,block:wrist_flex
      init_from: multirun/demo_explanation,null

# @package _global_
# make study-fetch-reach-laptop, step 3 (#12, docs/results/fetch_reach_laptop/): the paper's FetchReach
# evaluation phase at laptop scale. MLP-SAC 64-64 on FetchReachJoint with gravity compensation,
# standard + 8 occlusions + 7 blockings x 5 seeds = 80 runs, packed into 3 jobs: the settings
# whose networks have one shape train as one ensemble (standard + the 7 blockings: 40 members;
# the 7 joint occlusions: 35; the goal occlusion: 5). Each run is the run it would be alone.
defaults:
  - override /env: fetch_reach
  - override /net: mlp
  - override /budget: reduced

sweep_name: study_fetch_reach_evaluation
env:
  gravity_compensation: true
net:
  mlp_hidden: [64, 64]
budget:
  total_frames: 30000   # what fits 2 hours beside the GN phase (docs/results/fetch_reach_laptop/)
  init_random_frames: 2000
  eval_every: 2000
  eval_episodes: 10
  checkpoint_every: 10000
  final_k: 3
progress: false
setting: ${ensemble.settings.0}   # names the job's directory; each member gets its own
ensemble:
  size: 5
hydra:
  sweeper:
    params:
      seed: ${lrprl.seed_starts:5,${ensemble.size}}   # 5 seeds, ensemble.size per job
      ensemble.settings: ${lrprl.setting_packs:${env.name},${net.kind}}   # 3 packs, one shape each

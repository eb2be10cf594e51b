# lrprl-train: SAC runs (one, an ensemble or a pack). Schema: lrprl/runs/config.py (TrainConfig); bad overrides fail before training.
defaults:
  - train_schema
  - env: fetch_reach
  - net: gn
  - ablation: standard
  - budget: reduced
  - _self_

seed: 0
setting: ""         # sweepable ablation: standard | occlude:<entity> | block:<joint>
sweep_name: default # lrprl-train -m lands in multirun/<sweep_name>/ (a re-run skips done jobs)
device: auto        # auto = CUDA where present
torch_threads: 0    # 0 = torch's default
progress: true
explain_during_training: false   # log LRP relevance (/relevance) at every evaluation

hydra:
  run:   # deterministic, so relaunching the same command resumes the run
    dir: runs/${lrprl.run_dir:}
  sweep:
    dir: multirun/${sweep_name}
    subdir: ${lrprl.run_dir:}
  job:
    chdir: false
  callbacks:
    validate_launch:   # a run's or every sweep job's config and directories checked before anything is written
      _target_: lrprl.runs.sweep.ValidateLaunch

# lrprl-train: one SAC run. Schema: lrprl/config.py (TrainConfig); bad overrides fail before training.
defaults:
  - train_schema
  - env: fetch_reach
  - net: gn
  - ablation: none
  - budget: reduced
  - _self_

seed: 0
device: auto        # auto = CUDA where present
torch_threads: 0    # 0 = torch's default
progress: true
explain_during_training: false   # log LRP relevance (/relevance) at every evaluation

hydra:
  run:   # deterministic, so relaunching the same command resumes the run
    dir: runs/${env.name}/${net.kind}/${lrprl.tag:${ablation.kind},${ablation.entities},${ablation.joints},${ablation.mode}}/seed${seed}
  sweep:
    dir: multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${env.name}/${net.kind}/${lrprl.tag:${ablation.kind},${ablation.entities},${ablation.joints},${ablation.mode}}/seed${seed}
  job:
    chdir: false

# submitit's local executor: the SLURM code path, run as local processes (used by the tests).
defaults:
  - submitit_local
timeout_min: 60
cpus_per_task: 1
gpus_per_node: 0
tasks_per_node: 1
nodes: 1
submitit_folder: ${hydra.sweep.dir}/.submitit/%j

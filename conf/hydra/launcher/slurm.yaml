# SLURM through submitit: one array job, `array_parallelism` tasks at a time.
#   lrprl-train -m +experiment=walker2d_evaluation hydra/launcher=slurm hydra.launcher.partition=gpu
defaults:
  - submitit_slurm
partition: null          # your partition
timeout_min: 720
cpus_per_task: 2         # torch threads per job
gpus_per_node: 0         # >0 with device=auto puts the networks on CUDA
mem_gb: 8
tasks_per_node: 1
nodes: 1
array_parallelism: 64
submitit_folder: ${hydra.sweep.dir}/.submitit/%j

# SLURM through submitit: one array job, `array_parallelism` tasks at a time.
#   lrprl-train -m +experiment=walker2d_evaluation hydra/launcher=slurm hydra.launcher.partition=gpu
# Each field is an sbatch option (submitit's SlurmQueueConf); docs/sweeps.md "On a cluster".
defaults:
  - submitit_slurm
partition: null          # your partition (null: the cluster's default)
timeout_min: 720         # --time; a job that reaches it is requeued and resumes (max_num_timeout)
cpus_per_task: 2         # --cpus-per-task, and the job's torch threads
mem_gb: ${lrprl.job_mem_gb:2.0,0.25}   # --mem: 2 GiB + per run 0.25 GiB + its replay buffer (lrprl/runs/resources.py)
gpus_per_node: 0         # >0 with device=auto puts the networks on CUDA
tasks_per_node: 1
nodes: 1
array_parallelism: 64
# Preemption and the time limit: SLURM sends USR2 `signal_delay_s` seconds before the limit (and a
# preemption or `scancel --signal=USR2` at once); lrprl-train checkpoints every run at the end of
# the batch it is in, then submitit requeues the job, which resumes bit for bit. The lead time
# must cover one batch (budget.frames_per_batch frames and their updates) and a checkpoint.
signal_delay_s: 300
max_num_timeout: 20      # requeues after reaching the time limit (preemptions do not count)
additional_parameters:
  requeue: true          # --requeue: the scheduler may requeue the job when it preempts it
submitit_folder: ${hydra.sweep.dir}/.submitit/%j

# Parallel jobs on this machine (joblib). torch threads per job = cores // n_jobs (lrprl-train).
defaults:
  - joblib
n_jobs: 2

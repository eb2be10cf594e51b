# lrprl-explain: LRP explanation of trained runs (Algorithm 1). Schema: lrprl/apps/schemas.py (ExplainConfig).
#   lrprl-explain runs=[multirun/fetch_reach_explanation]   # every done run below a sweep
#   lrprl-explain runs=[runs/fetch_reach/gn/standard/seed0] rule.name=zplus sign=abs
defaults:
  - explain_schema
  - override hydra/job_logging: stdout   # no log file: lrprl writes only into `out`
  - _self_

runs: []
episodes: 20
sign: signed          # signed (authors) | abs
seed_at: mean         # relevance starts at the mean μ (authors) | action: tanh(μ), the executed action
seed_norm: none       # pooling the seeds: none (their raw mean, the paper's) | max (each seed to max |R| = 1 first)
log_to_runs: true
training: true
out: null

hydra:   # lrprl writes only into `out`: nothing is created before the inputs are checked
  run:
    dir: .
  output_subdir: null
  job:
    chdir: false

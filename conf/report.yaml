# lrprl-report: the evaluation-phase report over sweeps. Schema: lrprl/config.py (ReportConfig).
#   lrprl-report sweeps=[multirun/fetch_reach_evaluation] relevance=multirun/fetch_reach_explanation/explain/relevance.json
defaults:
  - report_schema
  - _self_

sweeps: []
relevance: null     # a relevance.json from lrprl-explain (importance bars and faithfulness)
test: welch         # welch (per-seed final performance) | student_curves (the authors')
out: null           # default: <first sweep>/report

hydra:
  run:
    dir: ${lrprl.report_dir:${out},${sweeps}}
  job:
    chdir: false

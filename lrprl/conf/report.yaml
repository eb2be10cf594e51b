# lrprl-report: the evaluation-phase report over sweeps. Schema: lrprl/apps/schemas.py (ReportConfig).
#   lrprl-report sweeps=[multirun/fetch_reach_evaluation] relevance=multirun/fetch_reach_explanation/explain/relevance.json
defaults:
  - report_schema
  - override hydra/job_logging: stdout   # no log file: lrprl writes only into `out`
  - _self_

sweeps: []
relevance: null     # a relevance.json from lrprl-explain (importance bars and faithfulness)
faithfulness: []   # faithfulness.json files from lrprl-faithfulness (a test-time section each)
test: welch         # welch (per-seed final performance) | student_curves (the authors')
correction: holm    # of each family of p-values: holm (family-wise error) | bh (false discovery rate) | none
alpha: 0.05         # significance level (adjusted p ≤ alpha) and the level of the seeds-needed figure
out: null           # default: <first sweep>/report

hydra:   # lrprl writes only into `out`: nothing is created before the inputs are checked
  run:
    dir: .
  output_subdir: null
  job:
    chdir: false

#!/usr/bin/env bash
# Refresh the committed study from a finished `make study-fetch-reach` (run from the repository
# root): every run's result.json (no logs, no checkpoints), the explanation's relevance.json and
# figures, and the report regenerated from those copies, so that tests/test_study.py can check
# that the committed report is what lrprl-report makes of the committed runs.
set -euo pipefail
DST=docs/results/fetch_reach_laptop
copy_results() {  # copy_results <sweep> <destination>
  rm -rf "$2"
  (cd "$1" && find . -name result.json -not -path '*/explain/*') | while read -r f; do
    mkdir -p "$2/$(dirname "$f")" && cp "$1/$f" "$2/$f"
  done
}
copy_results multirun/study_fetch_reach_evaluation "$DST/runs"
copy_results multirun/study_fetch_reach_explanation "$DST/explanation_runs"
cp multirun/study_fetch_reach_explanation/explain/relevance.json "$DST/"
for f in importance importance_over_training; do
  cp "multirun/study_fetch_reach_explanation/explain/$f.png" "$DST/explanation_$f.png"
done
.venv/bin/lrprl-report "sweeps=[$DST/runs]" "relevance=$DST/relevance.json" "out=$DST"

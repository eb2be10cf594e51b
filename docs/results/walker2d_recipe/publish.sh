#!/usr/bin/env bash
# Publish one phase of the Walker2d study into docs/results/walker2d_recipe/ (run from the
# repository root; the make targets study-walker2d-{explain,evaluate,report} call it after
# training). Each phase's committed outputs are all the next phase needs:
#   explain   multirun/converged_walker2d_explanation -> mlp256/seed*/{result.json,actor.pt}, then
#             lrprl-explain of those agents (20 episodes each, no training) -> mlp256_explained/,
#             and seed 2 on video, coloured by relevance -> video/ (GIF: every 4th of its first 200 steps)
#   evaluate  multirun/converged_walker2d_evaluation -> runs/ (every run's result.json)
#   gn        multirun/walker2d_gn_explanation -> gn64/seed*/{result.json,actor.pt}, then
#             lrprl-explain of those GN agents (20 episodes each) -> gn64_explained/
#   faithfulness  lrprl-faithfulness of the explained agents (no training) -> mlp256_faithfulness/
#   report    lrprl-report of runs/ with mlp256_explained/relevance.json and
#             mlp256_faithfulness/faithfulness.json -> report/
set -euo pipefail
DST=docs/results/walker2d_recipe
BIN=${BIN:-.venv/bin}
SRC=${SRC:-multirun/converged_walker2d_explanation}  # or the recipe's own sweep of the same runs
# ship_and_explain SWEEP NET NAME: each standard seed's result.json + actor.pt into $DST/NAME/seed*,
# then lrprl-explain of them (20 episodes each, no training) into $DST/NAME_explained/
ship_and_explain() {
  for run in "$1"/walker2d/"$2"/standard/seed*; do
    test -f "$run/actor.pt" || { echo "$run: not done (no actor.pt)" >&2; exit 1; }
    mkdir -p "$DST/$3/$(basename "$run")"
    cp "$run/result.json" "$run/actor.pt" "$DST/$3/$(basename "$run")/"
  done
  "$BIN/lrprl-explain" "runs=[$DST/$3]" episodes=20 log_to_runs=false training=false "out=$DST/${3}_explained"
  rm -f "$DST/${3}_explained/relevance.npz"  # the same numbers as relevance.json
}
case "${1:?usage: publish.sh explain|gn|evaluate|faithfulness|report}" in
explain)
  ship_and_explain "$SRC" mlp mlp256
  "$BIN/lrprl-video" "run=$DST/mlp256/seed2" "out=$DST/video" gif_steps=200 gif_every=4 height=150 width=200
  rm -f "$DST/video/episode.mcap"  # the per-step relevance: lrprl-video makes it again in seconds
  ;;
evaluate)
  SRC=multirun/converged_walker2d_evaluation
  (cd "$SRC" && find . -name result.json) | while read -r f; do
    grep -q '"status": "done"' "$SRC/$f" || { echo "$SRC/$f: not done" >&2; exit 1; }
    mkdir -p "$DST/runs/$(dirname "$f")" && cp "$SRC/$f" "$DST/runs/$f"
  done
  ;;
gn)
  ship_and_explain "${GN:-multirun/walker2d_gn_explanation}" gn gn64  # (or the recipe's own sweep)
  ;;
faithfulness)
  "$BIN/lrprl-faithfulness" "runs=[$DST/mlp256]" torch_threads=1 "out=$DST/mlp256_faithfulness"
  ;;
report)
  "$BIN/lrprl-report" "sweeps=[$DST/runs]" "relevance=$DST/mlp256_explained/relevance.json" \
    "faithfulness=[$DST/mlp256_faithfulness/faithfulness.json]" "out=$DST/report"
  ;;
*) echo "usage: publish.sh explain|gn|evaluate|faithfulness|report" >&2; exit 2 ;;
esac

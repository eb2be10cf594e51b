#!/usr/bin/env bash
# Publish one phase of the converged FetchReachJoint study into docs/results/fetch_reach_recipe/
# (run from the repository root; the make targets study-fetch-reach-{explain,evaluate,report} call
# it after training). Each phase's committed outputs are all the next phase needs:
#   explain   multirun/converged_fetch_reach_explanation -> gn/seed*/{result.json,actor.pt}, then
#             lrprl-explain of those agents (20 episodes each, no training) -> gn_explained/
#   evaluate  multirun/converged_fetch_reach_evaluation -> runs/, lock_at_zero/ (every run's result.json)
#   faithfulness  lrprl-faithfulness of the committed GN and MLP agents (no training)
#             -> gn_faithfulness/, mlp_faithfulness/
#   report    lrprl-report of runs/ with gn_explained/relevance.json and both faithfulness.json -> report/
#   critics   the evaluation's standard MLP agents retrained to keep their critics (10 seeds, one
#             pack: multirun/converged_fetch_reach_evaluation/fetch_reach/mlp/standard) ->
#             critics/seed*/{result.json,actor.pt,critic.pt}, then lrprl-faithfulness of them, the
#             critic-based predictors beside six attribution methods -> critics_faithfulness/
#   adapt     multirun/converged_fetch_reach_adaptation -> adaptation/ (every adapted run's result.json), the
#             adapted runs' sources -> adaptation_sources/seed*/{result.json,actor.pt}, their
#             lrprl-explain -> adaptation_sources_explained/, one adaptation report per lock mode
#             -> adaptation_report/{lock,lock_at_zero}/
set -euo pipefail
DST=docs/results/fetch_reach_recipe
BIN=${BIN:-.venv/bin}
case "${1:?usage: publish.sh explain|evaluate|faithfulness|critics|report|adapt}" in
critics)
  SRC=${CRITICS:-multirun/converged_fetch_reach_evaluation/fetch_reach/mlp/standard}
  for run in "$SRC"/seed*; do
    test -f "$run/critic.pt" || { echo "$run: not done with its critics (no critic.pt)" >&2; exit 1; }
    mkdir -p "$DST/critics/$(basename "$run")"
    cp "$run/result.json" "$run/actor.pt" "$run/critic.pt" "$DST/critics/$(basename "$run")/"
  done
  "$BIN/lrprl-faithfulness" "runs=[$DST/critics]" torch_threads=1 "out=$DST/critics_faithfulness" \
    "methods=[lrp_epsilon,lrp_reference,gradient_x_input,saliency,integrated_gradients,deeplift]"
  ;;
explain)
  SRC=multirun/converged_fetch_reach_explanation/fetch_reach/gn/standard
  for run in "$SRC"/seed*; do
    test -f "$run/actor.pt" || { echo "$run: not done (no actor.pt)" >&2; exit 1; }
    mkdir -p "$DST/gn/$(basename "$run")"
    cp "$run/result.json" "$run/actor.pt" "$DST/gn/$(basename "$run")/"
  done
  "$BIN/lrprl-explain" "runs=[$DST/gn]" episodes=20 log_to_runs=false training=false "out=$DST/gn_explained"
  rm -f "$DST/gn_explained/relevance.npz"  # the same numbers as relevance.json
  ;;
evaluate)
  # every finished run of the sweep into runs/ (blockings locked at 0 into lock_at_zero/), added to
  # what is there: seeds trained on another machine or day stay; one run not done stops the phase
  SRC=multirun/converged_fetch_reach_evaluation
  (cd "$SRC" && find . -name result.json) | while read -r f; do
    grep -q '"status": "done"' "$SRC/$f" || { echo "$SRC/$f: not done" >&2; exit 1; }
    case "$f" in *block-lock_at_zero-*) to=lock_at_zero ;; *) to=runs ;; esac
    mkdir -p "$DST/$to/$(dirname "$f")" && cp "$SRC/$f" "$DST/$to/$f"
  done
  ;;
faithfulness)
  for net in gn mlp; do
    "$BIN/lrprl-faithfulness" "runs=[$DST/$net]" "out=$DST/${net}_faithfulness"
  done
  ;;
report)
  "$BIN/lrprl-report" "sweeps=[$DST/runs]" "relevance=$DST/gn_explained/relevance.json" \
    "faithfulness=[$DST/gn_faithfulness/faithfulness.json,$DST/mlp_faithfulness/faithfulness.json]" "out=$DST/report"
  "$BIN/lrprl-report" "sweeps=[$DST/runs/fetch_reach/mlp/standard,$DST/lock_at_zero]" "out=$DST/lock_at_zero_report"
  ;;
adapt)
  SRC=multirun/converged_fetch_reach_adaptation
  (cd "$SRC" && find . -name result.json) | while read -r f; do
    grep -q '"status": "done"' "$SRC/$f" || { echo "$SRC/$f: not done" >&2; exit 1; }
    mkdir -p "$DST/adaptation/$(dirname "$f")" && cp "$SRC/$f" "$DST/adaptation/$f"
  done
  # the adapted runs' sources (each run's init_from): their weights and result, and their LRP
  # explanation, the healthy policy's importance the report compares with each fault's drop
  grep -ho '"run_dir": "[^"]*/standard/seed[0-9]*"' "$DST"/adaptation/adapted/*/*/*/seed*/result.json |
    cut -d'"' -f4 | sort -u | while read -r run; do
    mkdir -p "$DST/adaptation_sources/$(basename "$run")"
    cp "$run/result.json" "$run/actor.pt" "$DST/adaptation_sources/$(basename "$run")/"
  done
  "$BIN/lrprl-explain" "runs=[$DST/adaptation_sources]" episodes=20 log_to_runs=false training=false \
    "out=$DST/adaptation_sources_explained"
  rm -f "$DST/adaptation_sources_explained/relevance.npz"
  # against the same fault from scratch: the evaluation's committed blocking runs of the same
  # joints, mode and seeds (the same training but for init_from: tests/test_study.py)
  for mode in lock lock_at_zero; do
    folder=$([ "$mode" = lock ] && echo runs || echo lock_at_zero)
    adapted=$(LC_ALL=C ls -d "$DST"/adaptation/adapted/fetch_reach/mlp/block-"$mode"-*/seed*)  # as the suite
    scratch=$(for run in $adapted; do
      echo "$DST/$folder/fetch_reach/mlp/$(basename "$(dirname "$run")")/$(basename "$run")"; done)
    sweeps=$(echo $adapted $scratch | tr ' ' ,)
    "$BIN/lrprl-report" "sweeps=[$sweeps]" "relevance=$DST/adaptation_sources_explained/relevance.json" \
      "out=$DST/adaptation_report/$mode"
  done
  ;;
*) echo "usage: publish.sh explain|evaluate|faithfulness|report|adapt" >&2; exit 2 ;;
esac

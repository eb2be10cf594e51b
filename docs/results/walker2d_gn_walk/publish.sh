#!/usr/bin/env bash
# Publish the Walker2d GN-walking curves into docs/results/walker2d_gn_walk/ (run from the
# repository root; make study-walker2d-gn-walk calls it after training, and it may run at any
# time while the runs train: a run's curve so far is read from its run.mcap).
#   curve  every run of the sweeps below -> curves.json (each run's config, its evaluations so
#          far, its frames and, once done, its cost) and curves.png
#   ship   the done runs -> <variant>/seed*/{result.json,actor.pt,critic.pt}, then lrprl-explain of
#          them (20 episodes each) -> <variant>_explained/
set -euo pipefail
DST=docs/results/walker2d_gn_walk
BIN=${BIN:-.venv/bin}
SWEEPS=${SWEEPS:-multirun/walker2d_gn_walk}  # one sweep per variant (sweep_name=…)
case "${1:-curve}" in
curve)
  "$BIN/python" - "$DST" $SWEEPS <<'PY'
import json, sys
from pathlib import Path

from lrprl.runs.mcap_log import read_log
from lrprl.analysis.figures import learning_curves_figure

dst, sweeps = Path(sys.argv[1]), sys.argv[2:]
runs = []
for sweep in sweeps:
    for log in sorted(Path(sweep).glob("walker2d/*/*/seed*/run.mcap")):
        run = log.parent
        result = json.loads((run / "result.json").read_text()) if (run / "result.json").is_file() else {}
        config = json.loads(read_log(log).metadata["config"]["json"])
        evals = [{k: m[k] for k in ("frame", "return", "length")} for m in read_log(log).topic("/eval")]
        runs.append({"sweep": sweep, "run_dir": str(run), "seed": config["seed"], "net": config["net"],
                     "status": result.get("status", "running"), "evals": evals,
                     "train_wall_s": result.get("train_wall_s"), "train_cpu_s": result.get("train_cpu_s")})
(dst / "curves.json").write_text(json.dumps(runs, indent=1))
learning_curves_figure(runs, dst / "curves.png")
for r in runs:
    last = r["evals"][-1] if r["evals"] else {}
    print(f"{r['run_dir']}: {r['status']}, {len(r['evals'])} evaluations, last {last}")
PY
  ;;
ship)
  for sweep in $SWEEPS; do
    variant=$(basename "$sweep")
    for run in "$sweep"/walker2d/gn/standard/seed*; do
      test -f "$run/critic.pt" || { echo "$run: not done (no critic.pt)" >&2; continue; }
      mkdir -p "$DST/$variant/$(basename "$run")"
      cp "$run/result.json" "$run/actor.pt" "$run/critic.pt" "$DST/$variant/$(basename "$run")/"
    done
    test -d "$DST/$variant" || continue
    "$BIN/lrprl-explain" "runs=[$DST/$variant]" episodes=20 log_to_runs=false training=false "out=$DST/${variant}_explained"
    rm -f "$DST/${variant}_explained/relevance.npz"
  done
  ;;
*) echo "usage: publish.sh curve|ship" >&2; exit 2 ;;
esac

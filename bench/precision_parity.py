"""bf16 vs fp32 learning-curve parity from two finished ensembles (or any runs), as the README reports it.

    lrprl-train env=walker2d net=mlp budget=reduced budget.total_frames=30000 budget.eval_every=3000 \\
        budget.eval_episodes=5 ensemble.size=5 sac.precision=fp32 torch_threads=1 hydra.run.dir=P/fp32/seed0
    (the same with sac.precision=bf16 into P/bf16/seed0), then
    python bench/precision_parity.py P/fp32 P/bf16

Per precision: final performance (mean of the last ``final_k`` evaluations) and curve mean (mean
of every evaluation) per seed, their mean ± sd over seeds, and Welch's t-test between the two.
"""

from __future__ import annotations

import sys
from pathlib import Path

from lrprl.analysis import stats
from lrprl.runs.finding import find_runs
from lrprl.runs.run import read_result


def numbers(folder: str) -> dict[str, list[float]]:
    out = {"final": [], "curve": []}
    for run_dir in find_runs([folder]):
        r = read_result(run_dir)
        if r and r["status"] == "done":
            out["final"].append(r["final_performance"])
            out["curve"].append(sum(e["return"] for e in r["eval_curve"]) / len(r["eval_curve"]))
    return out


def main() -> None:
    a, b = sys.argv[1:3]
    na, nb = numbers(a), numbers(b)
    for key in ("final", "curve"):
        for name, n in ((a, na), (b, nb)):
            m, lo, hi = stats.mean_ci(n[key])
            print(
                f"{key:5} {Path(name).name:6} n={len(n[key])} mean {m:8.1f}  95% CI [{lo:7.1f}, {hi:7.1f}]  seeds {[round(x, 1) for x in n[key]]}"
            )
        print(f"{key:5} Welch p = {stats.welch_p(na[key], nb[key]):.3f}")


if __name__ == "__main__":
    main()

"""Print a learning curve as a markdown table from committed runs: ``result.json``'s eval_curve.

    python docs/results/curve_table.py docs/results/<study>/runs/seed*   # one column per run
"""

import json
import sys
from pathlib import Path


def main(run_dirs):
    runs = {Path(d).name: json.loads((Path(d) / "result.json").read_text()) for d in run_dirs}
    frames = sorted({e["frame"] for r in runs.values() for e in r["eval_curve"]})
    names = list(runs)
    print("| frames | " + " | ".join(f"{n} return (success)" for n in names) + " | mean return | mean success |")
    print("|---" * (len(names) + 3) + "|")
    for f in frames:
        cells, rets, succ = [], [], []
        for n in names:
            e = next((e for e in runs[n]["eval_curve"] if e["frame"] == f), None)
            cells.append(f"{e['return']:.2f} ({e['success']:.1f})" if e else "")
            if e:
                rets.append(e["return"])
                succ.append(e["success"])
        mean = f"{sum(rets) / len(rets):.2f} | {sum(succ) / len(succ):.2f}" if rets else " | "
        print(f"| {f} | " + " | ".join(cells) + f" | {mean} |")
    last = [f for f in frames if f > frames[-1] * 0.8 - 1e-9]  # the last 20 % of frames
    if len(last) >= 2:
        means = [
            sum(e["return"] for r in runs.values() for e in r["eval_curve"] if e["frame"] == f)
            / sum(1 for r in runs.values() for e in r["eval_curve"] if e["frame"] == f)
            for f in last
        ]
        n, mf, mm = len(last), sum(last) / len(last), sum(means) / len(means)
        slope = sum((f - mf) * (m - mm) for f, m in zip(last, means)) / sum((f - mf) ** 2 for f in last)
        print(f"\nTrend of the mean return over the last 20 % of frames ({last[0]}-{last[-1]}, {n} evaluations): "
              f"{slope * 10000:+.3f} per 10k frames (least squares)")
    finals = [(n, r["final_performance"], r.get("final_success")) for n, r in runs.items()]
    print()
    print("Final (mean of the last evaluations): " + ", ".join(f"{n} {p:.2f} (success {s:.2f})" for n, p, s in finals))
    print(f"mean {sum(p for _, p, _ in finals) / len(finals):.2f}, success {sum(s for *_, s in finals) / len(finals):.2f}")


if __name__ == "__main__":
    main(sys.argv[1:])

"""Whole ``lrprl-train`` runs of this tree against a baseline commit, measured in the same run.

    python bench/train_speed.py [--baseline 71d0572] [--cases mlp64x8 mlp64x40 mlp256x8 gn64x3 mlp256x1]
                                [--frames 1500] [--repeats 3] [--threads 1 2] [--json bench/train_speed.json]
    python bench/train_speed.py --profile [--cases ...]    # where this tree's time goes

Each case is the job ``lrprl-train`` runs (the config composed from the tree's own ``conf/`` by
Hydra, then ``lrprl.sac.train_job``): FetchReachJoint with gravity compensation, a pack of K seeds
(``ensemble.size=K``), ``--frames`` frames per agent of which a fifth random, evaluations (4
episodes) and checkpoints every half. The baseline is a ``git worktree`` of ``--baseline`` (lrprl
0.2 by default); every repeat runs both sides one after the other, each in a fresh interpreter on
the same venv, with ``torch_threads`` set. agent-frames/s = K × frames / seconds of ``train_job``
(building the runs, collecting, updating, evaluating, checkpointing; not the interpreter's
imports). Printed: the medians and their ratio; ``--json``: every timing.

``--profile``: one run of each case by this tree with its ``Trainer`` methods timed (collect,
sample, update, evaluate, checkpoint): the split of the run's time.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
from datetime import date
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CASES = {  # name: (net overrides, K)
    "mlp64x8": (["net=mlp", "net.mlp_hidden=[64,64]"], 8),
    "mlp64x40": (["net=mlp", "net.mlp_hidden=[64,64]"], 40),
    "mlp256x8": (["net=mlp", "net.mlp_hidden=[256,256]"], 8),
    "gn64x3": (["net=gn", "net.gn_hidden=[64,32]"], 3),
    "mlp256x1": (["net=mlp", "net.mlp_hidden=[256,256]"], 1),
}

# What runs in the child interpreter (PYTHONPATH = the tree): compose, train, print the seconds.
CHILD = r"""
import json, sys, time
import torch
import lrprl.apps.train as app
from hydra import compose, initialize_config_dir
from lrprl.sac import train_job
overrides, job_dir, profile = json.loads(sys.argv[1]), sys.argv[2], sys.argv[3] == "1"
with initialize_config_dir(app.CONF_DIR, version_base="1.3"):
    cfg = compose("train", overrides)
torch.set_num_threads(cfg.torch_threads)
spent = {}
if profile:
    from lrprl.sac.loop import Trainer
    def timed(name, f):
        def g(*a, **k):
            t = time.perf_counter()
            try:
                return f(*a, **k)
            finally:
                spent[name] = spent.get(name, 0.0) + time.perf_counter() - t
        return g
    for name in ("collect", "sample", "update", "evaluate", "checkpoint"):
        setattr(Trainer, name, timed(name, getattr(Trainer, name)))
start = time.perf_counter()
results = train_job(cfg, job_dir)
seconds = time.perf_counter() - start
assert all(r["status"] == "done" for r in results.values()), results
print(json.dumps({"seconds": seconds, "spent": spent}))
"""


def overrides(case: str, frames: int, threads: int) -> list[str]:
    net, k = CASES[case]
    return [
        *net,
        "env.gravity_compensation=true",
        f"ensemble.size={k}",
        f"budget.total_frames={frames}",
        f"budget.init_random_frames={frames // 5}",
        f"budget.eval_every={frames // 2}",
        "budget.eval_episodes=4",
        f"budget.checkpoint_every={frames // 2}",
        "sac.buffer_size=100000",
        f"torch_threads={threads}",
        "progress=false",
    ]


def run_once(tree: Path, case: str, frames: int, threads: int, profile: bool = False) -> dict:
    """One ``train_job`` of ``case`` by the lrprl in ``tree``, in a fresh interpreter."""
    with tempfile.TemporaryDirectory() as job_dir:
        env = os.environ | {"PYTHONPATH": str(tree), "HYDRA_FULL_ERROR": "1"}
        args = [
            sys.executable,
            "-c",
            CHILD,
            json.dumps(overrides(case, frames, threads)),
            job_dir,
            str(int(profile)),
        ]
        done = subprocess.run(args, cwd=tree, env=env, capture_output=True, text=True)
        if done.returncode:
            raise RuntimeError(f"{case} in {tree} failed:\n{done.stderr[-3000:]}")
        return json.loads(done.stdout.strip().splitlines()[-1])


def baseline_tree(commit: str, where: Path) -> Path:
    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", "-f", str(where), commit],
                   check=True, capture_output=True)  # fmt: skip
    return where


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--baseline", default="71d0572", help="the commit to measure against (lrprl 0.2)")
    p.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    p.add_argument("--frames", type=int, default=1500, help="frames per agent")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--threads", type=int, nargs="+", default=[1])
    p.add_argument("--json", type=Path, default=None, help="write every timing here")
    p.add_argument("--profile", action="store_true", help="this tree only: where the time goes")
    args = p.parse_args()
    if args.profile:
        for case in args.cases:
            r = run_once(ROOT, case, args.frames, args.threads[0], profile=True)
            k, total = CASES[case][1], r["seconds"]
            split = "  ".join(f"{n} {s / total:5.1%}" for n, s in r["spent"].items())
            print(
                f"{case:9} {k * args.frames / total:8.1f} agent-frames/s  {split}  (rest {1 - sum(r['spent'].values()) / total:.1%})"
            )
        return
    record = {"date": str(date.today()), "machine": platform.processor() or platform.machine(),
              "cpus": os.cpu_count(), "baseline": args.baseline, "frames": args.frames, "rows": []}  # fmt: skip
    print(
        f"agent-frames/s of whole runs, {args.frames} frames per agent, medians of {args.repeats}; baseline {args.baseline}"
    )
    print(f"{'case':9} {'threads':>7} {'baseline':>9} {'this':>9} {'ratio':>6}")
    with tempfile.TemporaryDirectory() as tmp:
        base = baseline_tree(args.baseline, Path(tmp) / "baseline")
        try:
            for threads in args.threads:
                for case in args.cases:
                    k = CASES[case][1]
                    rates = {"baseline": [], "this": []}
                    for _ in range(args.repeats):
                        for side, tree in (("baseline", base), ("this", ROOT)):
                            rates[side].append(
                                k * args.frames / run_once(tree, case, args.frames, threads)["seconds"]
                            )
                    med = {side: statistics.median(v) for side, v in rates.items()}
                    ratio = med["this"] / med["baseline"]
                    print(
                        f"{case:9} {threads:>7} {med['baseline']:>9.1f} {med['this']:>9.1f} {ratio:>6.2f}",
                        flush=True,
                    )
                    record["rows"].append({"case": case, "k": k, "threads": threads, "rates": rates,
                                           "median": med, "ratio": ratio})  # fmt: skip
        finally:
            subprocess.run(
                ["git", "-C", str(ROOT), "worktree", "remove", "--force", str(base)], capture_output=True
            )
    if args.json:
        args.json.write_text(json.dumps(record, indent=1) + "\n")


if __name__ == "__main__":
    main()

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

``--profile``: two runs of each case by this tree. One with its ``Trainer`` methods timed
(collect, update — sampling inside it —, evaluate, checkpoint) and MuJoCo's own ``mj_step`` calls:
the split of the run's time. One with the third and fourth batches' updates under
``torch.profiler``: the GEMM ops' (``bmm``, ``baddbmm``, ``mm``, ``addmm``) self time and FLOP per
SAC step, and this core's fp32 GEMM peak. MuJoCo and the GEMMs are what no fp32 rewrite of the
same algorithm avoids: the run's seconds over their sum bound what any rewrite can buy this tree
(with the GEMMs as they run, and at peak).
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
    "gn64x1": (["net=gn", "net.gn_hidden=[64,32]"], 1),
    "mlp256x1": (["net=mlp", "net.mlp_hidden=[256,256]"], 1),
}

# What runs in the child interpreter (PYTHONPATH = the tree): compose, train, print the seconds.
CHILD = r"""
import json, sys, time
import torch
import lrprl.apps.train as app
from hydra import compose, initialize_config_dir
from lrprl.sac import train_job
overrides, job_dir, mode = json.loads(sys.argv[1]), sys.argv[2], sys.argv[3]
with initialize_config_dir(app.CONF_DIR, version_base="1.3"):
    cfg = compose("train", overrides)
torch.set_num_threads(cfg.torch_threads)
spent = {}
if mode != "time":  # (this tree's Trainer; the baseline only runs "time")
    from lrprl.sac.loop import Trainer
if mode == "split":  # the Trainer's methods timed, and MuJoCo's own stepping (every mj_step call)
    def timed(name, f):
        def g(*a, **k):
            t = time.perf_counter()
            try:
                return f(*a, **k)
            finally:
                spent[name] = spent.get(name, 0.0) + time.perf_counter() - t
        return g
    for name in ("collect", "update", "evaluate", "checkpoint"):
        setattr(Trainer, name, timed(name, getattr(Trainer, name)))
    Trainer.sample = timed("(sample, in update)", Trainer.sample)
    import mujoco
    mujoco.mj_step = timed("mujoco", mujoco.mj_step)
if mode == "gemm":  # the third and fourth batches' updates under torch.profiler: the GEMM ops' time and flop per SAC step
    update, calls = Trainer.update, []
    def profiled(self, n):
        calls.append(n)
        if len(calls) not in (3, 4):
            return update(self, n)
        from torch.profiler import profile
        with profile(with_flops=len(calls) == 4) as p:  # the time, then (shapes recorded) the flop
            update(self, n)
        gemm = [e for e in p.key_averages() if e.key in ("aten::bmm", "aten::baddbmm", "aten::mm", "aten::addmm")]
        if len(calls) == 3:
            spent["gemm per SAC step"] = sum(e.self_cpu_time_total for e in gemm) / 1e6 / n
        else:
            spent["gemm flop per SAC step"] = sum(e.flops for e in gemm) / n
    Trainer.update = profiled
    def peak():  # this core's fp32 GEMM rate: a 4096 x 256 x 256 product, best of 20
        a, b = torch.randn(4096, 256), torch.randn(256, 256)
        best = min(_timed_mm(a, b) for _ in range(20))
        return 2 * 4096 * 256 * 256 / best
    def _timed_mm(a, b):
        t = time.perf_counter()
        torch.mm(a, b)
        return time.perf_counter() - t
    spent["peak flop/s"] = peak()
start = time.perf_counter()
results = train_job(cfg, job_dir)
seconds = time.perf_counter() - start
assert all(r["status"] == "done" for r in results.values()), results
spent["SAC steps"] = sum(r["updates"] for r in results.values()) / len(results)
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


def run_once(tree: Path, case: str, frames: int, threads: int, mode: str = "time") -> dict:
    """One ``train_job`` of ``case`` by the lrprl in ``tree``, in a fresh interpreter."""
    with tempfile.TemporaryDirectory() as job_dir:
        env = os.environ | {"PYTHONPATH": str(tree), "HYDRA_FULL_ERROR": "1"}
        args = [
            sys.executable,
            "-c",
            CHILD,
            json.dumps(overrides(case, frames, threads)),
            job_dir,
            mode,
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
            r = run_once(ROOT, case, args.frames, args.threads[0], "split")
            g = run_once(ROOT, case, args.frames, args.threads[0], "gemm")["spent"]
            k, total, spent = CASES[case][1], r["seconds"], r["spent"]
            steps = spent.pop("SAC steps")
            floor = {"mujoco": spent.pop("mujoco"), "gemm": g["gemm per SAC step"] * steps,
                     "gemm at peak": g["gemm flop per SAC step"] * steps / g["peak flop/s"]}  # fmt: skip
            split = "  ".join(f"{n} {s / total:5.1%}" for n, s in spent.items())
            rest = total - sum(v for n, v in spent.items() if not n.startswith("("))
            print(
                f"{case:9} {k * args.frames / total:8.1f} agent-frames/s  {split}  (rest {rest / total:.1%})"
            )
            bound = "  ".join(f"{n} {s / total:5.1%}" for n, s in floor.items())
            print(f"{'':9} {bound} (peak {g['peak flop/s'] / 1e9:.0f} GFLOP/s)  -> at most "
                  f"{total / (floor['mujoco'] + floor['gemm']):.2f}x this tree with these GEMMs, "
                  f"{total / (floor['mujoco'] + floor['gemm at peak']):.2f}x with GEMMs at peak")  # fmt: skip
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

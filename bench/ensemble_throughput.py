"""Seed ensembles against lone runs, on Walker2d, batch 256, measured in the same run.

    python bench/ensemble_throughput.py [--sizes 1 4 16] [--nets mlp gn mlp64] [--updates 20] [--device cpu]
    python bench/ensemble_throughput.py --loop [--sizes 1 8 32] [--frames 1200] [--nets mlp mlp64 gn] [--precision bf16]

Default: per-agent SAC updates/s of K lone agents (each a stack of one, one after the other, as
K processes would share the cores) vs one ensemble of K (lrprl.sac: the update step of the
training loop over the stacked parameters), fp32 and bf16 autocast. ``--loop``: agent-frames/s of whole training runs (collect, store, UTD-1
updates, evaluations off) of K seeds as today's joblib launcher runs them (2 single-agent
processes, 1 thread each), against 2 processes of K/2-member ensembles (what a sweep on the
local launcher does with ``ensemble.size=K/2``) and one K-member ensemble (all threads); every
side runs ``lrprl.sac.train``, the loop ``lrprl-train`` runs.

Each timing includes what a training step does around the arithmetic: every member samples its
batch from its own replay buffer in its own RNG stream. Blocks are interleaved and the median is
reported; ``ratio`` is ensemble/lone per-agent updates per second, measured in this run.
"""

from __future__ import annotations

import argparse
import multiprocessing
import statistics
import tempfile
import time
from pathlib import Path

import torch
from omegaconf import OmegaConf

from lrprl.nets.builders import obs_keys
from lrprl.runs.config import TrainConfig
from lrprl.runs.run import config_hash, plain_config
from lrprl.sac import train
from lrprl.sac.loop import Trainer
from lrprl.sac.loss import batch_keys
from lrprl.sac.member import open_member


def config(net: str, device: str, precision: str = "fp32") -> dict:
    """``net``: mlp (256-256), mlp64 (64-64) or gn (256/128)."""
    cfg = OmegaConf.structured(TrainConfig)
    cfg.env.name, cfg.net.kind, cfg.device, cfg.sac.buffer_size = (
        "walker2d",
        net.removesuffix("64"),
        device,
        10_000,
    )
    if net == "mlp64":
        cfg.net.mlp_hidden = [64, 64]
    cfg.sac.precision, cfg.progress = precision, False
    return plain_config(cfg)


def _runs(args) -> None:
    """One process of the baseline (its seeds one after the other) or of the ensemble side."""
    cfg, seeds, root, together = args
    torch.set_num_threads(1)
    if together:
        train(OmegaConf.create(cfg), {s: Path(root) / f"seed{s}" for s in seeds})
    else:
        for seed in seeds:
            train(OmegaConf.create(cfg), {seed: Path(root) / f"seed{seed}"})


def loop(net: str, k: int, frames: int, device: str, precision: str = "fp32") -> dict[str, float]:
    """Agent-frames/s of K seeds: in 2 single-agent processes (joblib's way, fp32), in 2 processes
    of K/2-member ensembles (a sweep on the local launcher), and in one K-member ensemble (both at
    ``precision``)."""
    cfg = config(net, device)
    cfg["budget"] |= {"total_frames": frames, "init_random_frames": frames // 3, "eval_every": 0,
                      "checkpoint_every": 0, "frames_per_batch": 50}  # fmt: skip
    ens = config(net, device, precision) | {"budget": cfg["budget"]}
    rates = {}
    with tempfile.TemporaryDirectory() as root:
        for name, together in (("lone x2", False), ("ensemble x2", True)):
            start = time.perf_counter()
            run_cfg = ens if together else cfg
            jobs = [(run_cfg, list(range(k))[i::2], f"{root}/{name}", together) for i in range(min(k, 2))]
            with multiprocessing.get_context("spawn").Pool(len(jobs)) as pool:
                pool.map(_runs, jobs)
            rates[name] = k * frames / (time.perf_counter() - start)
        start = time.perf_counter()
        train(OmegaConf.create(ens), {s: Path(root) / f"one/seed{s}" for s in range(k)})
        rates["ensemble x1"] = k * frames / (time.perf_counter() - start)
    return rates


def members(cfg: dict, k: int, device, root: str) -> list:
    """K runs as the loop opens them, their replay buffers filled with 1000 steps."""
    keys = batch_keys(obs_keys(cfg["net"]["kind"]))
    out = []
    for seed in range(k):
        c = cfg | {"seed": seed}
        (Path(root) / f"seed{seed}").mkdir(parents=True)
        m = open_member(c, config_hash(c), Path(root) / f"seed{seed}", None, device, [])
        m.buffer.extend(m.env.rollout(1000, break_when_any_done=False).select(*keys))
        out.append(m)
    return out


def rate(trainer: Trainer, n: int, device) -> float:
    """Per-agent updates/s of the training loop's update step (sampling included)."""
    start = time.perf_counter()
    trainer.update(n)
    if device.type == "cuda":
        torch.cuda.synchronize()
    return len(trainer.members) * n / (time.perf_counter() - start)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--sizes", type=int, nargs="+", default=[1, 4, 16])
    p.add_argument("--nets", nargs="+", default=["mlp", "gn"])
    p.add_argument("--updates", type=int, default=20)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--device", default="cpu")
    p.add_argument("--loop", action="store_true", help="whole training runs, against 2 lone processes")
    p.add_argument("--frames", type=int, default=1500, help="--loop: frames per agent")
    p.add_argument("--precision", default="fp32", help="--loop: the ensembles' sac.precision (lone: fp32)")
    args = p.parse_args()
    device = torch.device(args.device)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, device {device}")
    if args.loop:
        print(
            f"agent-frames/s, {args.frames} frames per agent, ensembles in {args.precision}; ratios against 2 lone fp32 processes"
        )
        print(f"{'net':6} {'K':>3} {'lone x2':>8} {'ens x2':>8} {'ens x1':>8} {'x2/lone':>8} {'x1/lone':>8}")
        for net in args.nets:
            for k in args.sizes:
                r = loop(net, k, args.frames, args.device, args.precision)
                base = r["lone x2"]
                print(
                    f"{net:6} {k:>3} {base:>8.1f} {r['ensemble x2']:>8.1f} {r['ensemble x1']:>8.1f}"
                    f" {r['ensemble x2'] / base:>8.2f} {r['ensemble x1'] / base:>8.2f}"
                )
        return
    print(f"{'net':6} {'K':>3} {'lone/s':>8} {'fp32/s':>8} {'bf16/s':>8} {'fp32/lone':>9} {'bf16/lone':>9}")
    for net in args.nets:
        for k in args.sizes:
            with tempfile.TemporaryDirectory() as root:
                cfg = config(net, args.device)
                group = members(cfg, k, device, root)
                keys = obs_keys(cfg["net"]["kind"])
                lone = [Trainer([m], keys, device) for m in group]
                stacks = {p: Trainer(group, keys, device) for p in ("fp32", "bf16")}
                stacks["bf16"].stack.loss.precision = "bf16"
                times = {"lone": [], "fp32": [], "bf16": []}
                rate(lone[0], 2, device)  # warm up
                for trainer in stacks.values():
                    rate(trainer, 2, device)
                for _ in range(args.repeats):
                    times["lone"].append(k / sum(1 / rate(t, args.updates, device) for t in lone))
                    for prec, trainer in stacks.items():
                        times[prec].append(rate(trainer, args.updates, device))
                for trainer in (*lone, *stacks.values()):
                    trainer.collection.shutdown()
                for m in group:
                    m.finish("done")
            med = {key: statistics.median(v) for key, v in times.items()}
            print(
                f"{net:6} {k:>3} {med['lone']:>8.1f} {med['fp32']:>8.1f} {med['bf16']:>8.1f}"
                f" {med['fp32'] / med['lone']:>9.2f} {med['bf16'] / med['lone']:>9.2f}"
            )


if __name__ == "__main__":
    main()

"""Per-agent SAC updates/s: K lone agents (TorchRL ``SACLoss``, one after the other, as K
processes would share the cores) vs one ensemble of K (lrprl.ensemble, stacked + vmap),
fp32 and bf16 autocast, on Walker2d, batch 256.

    python bench/ensemble_throughput.py [--sizes 1 4 16] [--nets mlp gn] [--updates 20] [--device cpu]

Each timing includes what a training step does around the arithmetic: every member samples its
batch from its own replay buffer in its own RNG stream. Blocks are interleaved and the median is
reported; ``ratio`` is ensemble/lone per-agent updates per second, measured in this run.
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch
from omegaconf import OmegaConf

from lrprl.config import TrainConfig
from lrprl.ensemble import Member, StackedSAC, _obs_keys, _updates
from lrprl.run import plain_config
from lrprl.sac import Progress, build, update


def config(net: str, device: str, precision: str = "fp32") -> dict:
    cfg = OmegaConf.structured(TrainConfig)
    cfg.env.name, cfg.net.kind, cfg.device, cfg.sac.buffer_size = "walker2d", net, device, 10_000
    cfg.sac.precision = precision
    return plain_config(cfg)


def agents(cfg: dict, k: int, device) -> list:
    out = []
    for seed in range(k):
        torch.manual_seed(seed)
        agent = build(cfg, device)
        rollout = agent.env.rollout(1000, break_when_any_done=False)
        drop = ["observation", ("next", "observation")] if cfg["net"]["kind"] == "gn" else []
        agent.buffer.extend(rollout.exclude(*drop))
        out.append(agent)
    return out


class _Log:
    def log_metrics(self, *_):
        pass


def lone(agents_, n: int, device) -> float:
    start = time.perf_counter()
    for agent in agents_:
        for _ in range(n):
            update(agent.loss, agent.target, agent.optimizer, agent.buffer.sample().to(device))
    return len(agents_) * n / (time.perf_counter() - start)


def ensemble(stack: StackedSAC, members: list[Member], n: int, device) -> float:
    start = time.perf_counter()
    _updates(stack, members, n, device, final_k=1)
    if device.type == "cuda":
        torch.cuda.synchronize()
    return len(members) * n / (time.perf_counter() - start)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--sizes", type=int, nargs="+", default=[1, 4, 16])
    p.add_argument("--nets", nargs="+", default=["mlp", "gn"])
    p.add_argument("--updates", type=int, default=20)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--device", default="cpu")
    args = p.parse_args()
    device = torch.device(args.device)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, device {device}")
    print(f"{'net':4} {'K':>3} {'lone/s':>8} {'fp32/s':>8} {'bf16/s':>8} {'fp32/lone':>9} {'bf16/lone':>9}")
    for net in args.nets:
        for k in args.sizes:
            cfg = config(net, args.device)
            group = agents(cfg, k, device)
            members = [Member(cfg, "", None, {}, a, Progress(), None, None, [], logger=_Log()) for a in group]
            stacks = {
                prec: StackedSAC(group, config(net, args.device, prec)["sac"], _obs_keys(cfg), device)
                for prec in ("fp32", "bf16")
            }
            times = {"lone": [], "fp32": [], "bf16": []}
            lone(group[:1], 2, device)  # warm up
            for stack in stacks.values():
                ensemble(stack, members, 2, device)
            for _ in range(args.repeats):
                times["lone"].append(lone(group, args.updates, device))
                for prec, stack in stacks.items():
                    times[prec].append(ensemble(stack, members, args.updates, device))
            med = {key: statistics.median(v) for key, v in times.items()}
            print(
                f"{net:4} {k:>3} {med['lone']:>8.1f} {med['fp32']:>8.1f} {med['bf16']:>8.1f}"
                f" {med['fp32'] / med['lone']:>9.2f} {med['bf16'] / med['lone']:>9.2f}"
            )


if __name__ == "__main__":
    main()

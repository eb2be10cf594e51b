"""Time to explain a 1000-step Walker2d episode (all actions) with the batched LRP engine.

    python bench/lrp_throughput.py [--steps 1000] [--repeats 3]

Baselines measured in the same run, on the same states and policies (paper sizes: GN 256/128,
MLP 256-256):
* the literal loop of Algorithm 1: for every step and every action element one forward and one
  backward pass (LRP-0 through ReLU nets equals gradient × input, so this is the same quantity);
* one forward + backward pass of the policy on the whole batch (the cost of a training step's
  policy part), against which the batched explanation is expressed;
* the hand-written engine of lrprl 0.2 (``tests/oracle_lrp.py``, the tests' oracle; it knows the
  paper's GN and the MLP only), against which the module-following engine must not be slower.

Then the GN variants (``--variants``: the full block, 3 × 64, global and per-joint readout), which
only the module-following engine can explain, with their time against the paper's GN.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).parents[1] / "tests"))
from oracle_lrp import OracleLRP  # noqa: E402

from lrprl.envs import make_env
from lrprl.lrp import LRP, Epsilon
from lrprl.nets import build_actor_critic
from lrprl.nets.builders import GNPolicy


def timed_together(fns, repeats):
    """Median seconds of each of ``fns``, run in turn in every repeat (a drift of the machine's
    speed falls on all alike)."""
    times = [[] for _ in fns]
    for _ in range(repeats):
        for fn, own in zip(fns, times):
            start = time.perf_counter()
            fn()
            own.append(time.perf_counter() - start)
    return [statistics.median(t) for t in times]


def timed(fn, repeats):
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument(
        "--literal-steps", type=int, default=100, help="steps timed for the literal loop (scaled)"
    )
    args = parser.parse_args()
    torch.manual_seed(0)
    print(
        f"torch {torch.__version__}, {torch.get_num_threads()} threads, Walker2d-v5, {args.steps} steps x 6 actions"
    )
    print(
        f"{'net':<5}{'batched s':>11}{'literal s':>11}{'literal/batched':>17}{'fwd+bwd s':>11}"
        f"{'batched/fwd+bwd':>17}{'hand-written s':>16}{'hand-written/batched':>22}"
    )
    paper = None
    for net in ("gn", "mlp"):
        b, lit, fb, hand = bench_net(net, args)
        paper = paper or b
        print(
            f"{net:<5}{b:>11.3f}{lit:>11.2f}{lit / b:>17.1f}{fb:>11.3f}{b / fb:>17.2f}{hand:>16.3f}{hand / b:>22.2f}"
        )
    print(
        f"\nGN variants (the module-following engine only), against the paper's GN 256/128 ({paper:.3f} s):"
    )
    for name, options in VARIANTS.items():
        b = bench_variant(options, args)
        print(f"{name:<28}{b:>8.3f} s{b / paper:>8.2f}x")


VARIANTS = {
    "paper GN 64/32": dict(hidden=(64, 32)),
    "full 3x64, global readout": dict(hidden=(64, 64, 64), block="full"),
    "full 3x64, joint readout": dict(hidden=(64, 64, 64), block="full", readout="joint"),
}


def bench_variant(options, args):
    env = make_env("walker2d", obs="graph", seed=0)
    actor, _ = build_actor_critic("gn", env.entity_graph, env.action_spec, **options)
    states = env.rollout(args.steps, break_when_any_done=False)
    lrp = LRP(actor, env.entity_graph, Epsilon(), track_absorbed=False)
    lrp(states)
    return timed(lambda: lrp(states), args.repeats)


def bench_net(net, args):
    """(batched LRP s, literal loop s scaled to all steps, forward+backward s) for one net."""
    env = make_env("walker2d", obs="graph" if net == "gn" else "flat", seed=0)
    actor, _ = build_actor_critic(net, env.entity_graph, env.action_spec)
    states = env.rollout(args.steps, break_when_any_done=False)
    lrp = LRP(actor, env.entity_graph, Epsilon(), track_absorbed=False)
    hand_written = OracleLRP(actor, env.entity_graph, Epsilon(), track_absorbed=False)
    policy = lrp.policy
    keys = (
        [("graph", "edges"), ("graph", "nodes"), ("graph", "globals")]
        if isinstance(policy, GNPolicy)
        else ["observation"]
    )

    def batched():
        lrp(states)

    def forward_backward():
        inputs = [states[k].clone().requires_grad_(True) for k in keys]
        loc, _ = policy(*inputs)
        loc.sum().backward()

    def literal():
        for t in range(args.literal_steps):
            inputs = [states[k][t : t + 1].clone().requires_grad_(True) for k in keys]
            loc, _ = policy(*inputs)
            for i in range(loc.shape[-1]):
                grads = torch.autograd.grad(loc[0, i], inputs, retain_graph=True, allow_unused=True)
                [x * g for x, g in zip(inputs, grads) if g is not None]

    batched(), forward_backward(), hand_written(states)  # warm-up
    b, hand = timed_together([batched, lambda: hand_written(states)], args.repeats)
    fb = timed(forward_backward, args.repeats)
    return b, timed(literal, 1) * args.steps / args.literal_steps, fb, hand


if __name__ == "__main__":
    main()

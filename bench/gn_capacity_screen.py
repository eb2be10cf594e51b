"""Capacity screen: can a candidate policy network even imitate a walking agent? Minutes per
network where an RL curve takes hours — use it to rule networks out, not in.

    python bench/gn_capacity_screen.py [--teachers 0,1,2] [--variants "full 3x64,paper 64/32"]
                                       [--steps 20000] [--episodes 30] [--roll 3]

For each committed walking MLP agent (``docs/results/walker2d_recipe/mlp256/seed<k>``, returns
~1 500–4 000): its own states (``--episodes`` episodes, a third each with action noise 0, 0.15,
0.3 for diversity), then for each candidate — the networks ``lrprl-train`` builds, named by the
same options as ``net.*`` (``GNPolicy(block=, hidden=, readout=, identity=)``, or the MLP) —
behaviour cloning on the pre-tanh mean (MSE, ``--steps`` Adam steps of 256 states at lr 1e-3,
90/10 train/validation split) and ``--roll`` deterministic 1000-step rollouts of the clone.
Beside each: the cost of one update (forward + backward on 256 states, ms, and relative to the
paper's GN 64/32 measured in the same run), and its symmetry under the legs swapped
(``lrprl.nets.symmetry``): max |μ(σs) − μ(s)| (0: invariant) and max |μ(σs) − σμ(s)| (0:
equivariant). The teacher's gait is asymmetric, so an equivariant student is handicapped here:
RL curves decide (``conf/experiment/walker2d_gn_walk.yaml``). Results:
``bench/results/gn_capacity_screen.json`` and a markdown table on stdout.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

from lrprl.envs import EnvOptions, make_gym_env
from lrprl.envs.entities import entity_graph
from lrprl.envs.transforms import ToGraph
from lrprl.explain.relevance import load_policy
from lrprl.nets.builders import GNPolicy, MLPPolicy
from lrprl.nets.symmetry import automorphisms

ROOT = Path(__file__).parents[1]
TEACHERS = ROOT / "docs" / "results" / "walker2d_recipe" / "mlp256"
VARIANTS = {  # name: the GNPolicy options (net.gn_block, net.gn_hidden, net.gn_readout, net.gn_identity)
    "paper 64/32": dict(hidden=(64, 32)),
    "paper 64/32 + identity": dict(hidden=(64, 32), identity=True),
    "paper 64/32 joint readout": dict(hidden=(64, 32), readout="joint"),
    "paper 3 blocks 64-64-32": dict(hidden=(64, 64, 32)),
    "paper 256/128": dict(hidden=(256, 128)),
    "full 2x64": dict(block="full", hidden=(64, 64)),
    "full 3x64": dict(block="full", hidden=(64, 64, 64)),
    "full 3x64 joint readout": dict(block="full", hidden=(64, 64, 64), readout="joint"),
    "full 3x64 joint readout + identity": dict(
        block="full", hidden=(64, 64, 64), readout="joint", identity=True
    ),
    "mlp 64-64": None,
}


class Student(torch.nn.Module):
    """A candidate on the flat observation: the GN reads ``ToGraph``'s graph of it."""

    def __init__(self, graph, options):
        super().__init__()
        n = len(graph.action_names)
        self.to_graph = ToGraph(graph) if options is not None else None
        self.net = (
            GNPolicy(graph, n, **options) if options is not None else MLPPolicy(graph.obs_dim, n, (64, 64))
        )

    def forward(self, obs):
        inputs = self.to_graph.graph_of(obs) if self.to_graph is not None else (obs,)
        return self.net(*inputs)[0]


def teacher_states(teacher, gym_env, episodes: int, rng: np.random.Generator):
    """``(states, teacher means)`` of ``episodes`` teacher episodes with some action noise."""
    states = []
    for episode in range(episodes):
        obs, _ = gym_env.reset(seed=1000 + episode)
        noise, done = 0.15 * (episode % 3), False
        while not done:
            states.append(obs.copy())
            with torch.no_grad():
                loc = teacher(torch.as_tensor(obs[None], dtype=torch.float32))[0][0].numpy()
            action = np.clip(np.tanh(loc) + noise * rng.standard_normal(loc.shape), -1, 1)
            obs, _, terminated, truncated, _ = gym_env.step(action)
            done = terminated or truncated
    states = torch.as_tensor(np.array(states), dtype=torch.float32)
    with torch.no_grad():
        return states, teacher(states)[0]


def clone(student, states, targets, steps: int, generator: torch.Generator):
    """``(validation MSE, ms per update)`` of behaviour cloning ``student`` on the states."""
    optimiser = torch.optim.Adam(student.parameters(), lr=1e-3)
    order = torch.randperm(len(states), generator=generator)
    train, val = order[: int(0.9 * len(order))], order[int(0.9 * len(order)) :]
    start = time.perf_counter()
    for _ in range(steps):
        batch = train[torch.randint(len(train), (256,), generator=generator)]
        loss = (student(states[batch]) - targets[batch]).pow(2).mean()
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
    per_update = (time.perf_counter() - start) / steps * 1e3
    with torch.no_grad():
        return float((student(states[val]) - targets[val]).pow(2).mean()), per_update


def rollout(policy, gym_env, episodes: int) -> tuple[float, float]:
    """Mean return and length of deterministic episodes of ``tanh(μ)``."""
    returns, lengths = [], []
    for episode in range(episodes):
        obs, _ = gym_env.reset(seed=5000 + episode)
        total, steps, done = 0.0, 0, False
        while not done:
            with torch.no_grad():
                action = torch.tanh(policy(torch.as_tensor(obs[None], dtype=torch.float32)))[0].numpy()
            obs, reward, terminated, truncated, _ = gym_env.step(action)
            total, steps, done = total + reward, steps + 1, terminated or truncated
        returns.append(total)
        lengths.append(steps)
    return float(np.mean(returns)), float(np.mean(lengths))


def symmetry(student, graph, states) -> tuple[float, float]:
    """``(max |μ(σs) − μ(s)|, max |μ(σs) − σμ(s)|)`` over the legs swap σ (NaN without one)."""
    swaps = automorphisms(graph)[1:]
    if not swaps:
        return float("nan"), float("nan")
    sigma, x = swaps[0], states[:512]
    with torch.no_grad():
        mu, mu_moved = student(x), student(sigma.observation(x, graph))
    return float((mu_moved - mu).abs().max()), float((mu_moved - sigma.actions_of(mu)).abs().max())


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--teachers", default="0,1,2", help="seeds of the committed walking MLP agents")
    parser.add_argument("--variants", default=",".join(VARIANTS), help="comma-separated names")
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--episodes", type=int, default=30)
    parser.add_argument("--roll", type=int, default=3)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--out", default=str(ROOT / "bench" / "results" / "gn_capacity_screen.json"))
    args = parser.parse_args()
    names = [n.strip() for n in args.variants.split(",")]
    unknown = [n for n in names if n not in VARIANTS]
    if unknown:
        parser.error(f"unknown variants {unknown}; valid: {', '.join(VARIANTS)}")
    torch.set_num_threads(args.threads)
    rows = []
    for seed in map(int, args.teachers.split(",")):
        actor, config, _ = load_policy(TEACHERS / f"seed{seed}")
        teacher = actor.module[0].module  # the MLPPolicy: observation → (μ, σ)
        gym_env = make_gym_env(EnvOptions.of_config(config))
        graph = entity_graph(config["env"]["name"])
        rng, generator = np.random.default_rng(seed), torch.Generator().manual_seed(seed)
        states, targets = teacher_states(teacher, gym_env, args.episodes, rng)
        teacher_return = rollout(lambda x, t=teacher: t(x)[0], gym_env, args.roll)
        print(
            f"teacher seed{seed}: {len(states)} states, rollout return {teacher_return[0]:.0f} ({teacher_return[1]:.0f} steps)"
        )
        for name in names:
            torch.manual_seed(seed)
            student = Student(graph, VARIANTS[name])
            mse, ms = clone(student, states, targets, args.steps, generator)
            ret, length = rollout(student, gym_env, args.roll)
            invariance, equivariance = symmetry(student, graph, states)
            rows.append(
                dict(teacher=seed, variant=name, options=VARIANTS[name], mse=mse, ms_per_update=ms, rollout_return=ret,
                     rollout_length=length, invariance=invariance, equivariance=equivariance, teacher_return=teacher_return[0])
            )  # fmt: skip
            print(f"  {name:<38} MSE {mse:.3f}  return {ret:6.0f} ({length:4.0f} steps)  {ms:5.1f} ms/update  "
                  f"|μ(σs)−μ(s)| {invariance:.1e}  |μ(σs)−σμ(s)| {equivariance:.1e}")  # fmt: skip
        gym_env.close()
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps({"args": vars(args), "rows": rows}, indent=2))
    print(table(rows, names))


def table(rows, names) -> str:
    """Markdown: per variant, the mean over teachers of MSE and return, and the cost per update."""
    base = np.mean([r["ms_per_update"] for r in rows if r["variant"] == "paper 64/32"] or [np.nan])
    lines = [
        "| student | symmetry | BC MSE (val) | rollout return | ms/update | × paper 64/32 |",
        "|---|---|---|---|---|---|",
    ]
    for name in names:
        mine = [r for r in rows if r["variant"] == name]
        inv, eq = max(r["invariance"] for r in mine), max(r["equivariance"] for r in mine)
        kind = "invariant" if inv < 1e-5 else "equivariant" if eq < 1e-5 else "none"
        ms = np.mean([r["ms_per_update"] for r in mine])
        returns = " / ".join(f"{r['rollout_return']:.0f}" for r in mine)
        mse = np.mean([r["mse"] for r in mine])
        lines.append(f"| {name} | {kind} | {mse:.3f} | {returns} | {ms:.1f} | {ms / base:.1f} |")
    return "\n".join(lines)


if __name__ == "__main__":
    main()

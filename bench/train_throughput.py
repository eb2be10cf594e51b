"""Throughput of the SAC update on Walker2d: TorchRL (lrprl.sac.update) vs plain PyTorch, same nets.

    python bench/train_throughput.py [--updates 30] [--repeats 3] [--sb3]

Both updates use the same policy/Q modules, batch 256, Adam 3e-4, twin Q with Polyak targets and
automatic temperature; they are interleaved in blocks and the median block is reported. The plain
update is what a hand-written SAC (CleanRL style) does, so ``torchrl/plain`` is the framework
overhead. With ``--sb3`` (and stable-baselines3 importable, e.g. from ``make bench-sb3``) it also
times env-steps/s with updates of lrprl's MLP-SAC training loop against SB3's SAC on the same
budget, both the TorchRL-SACLoss trainer and the ensemble-of-one path ``lrprl-train`` takes.
"""

from __future__ import annotations

import argparse
import copy
import statistics
import tempfile
import time
from pathlib import Path

import torch
from omegaconf import OmegaConf

from lrprl.config import NetKind, TrainConfig
from lrprl.ensemble import train_ensemble
from lrprl.envs.transforms import EDGES, GLOBALS, NODES
from lrprl.run import plain_config
from lrprl.sac import build, train, update


class PlainSAC:
    """The same SAC update written directly in PyTorch (no tensordict, no functional params)."""

    def __init__(self, actor, qvalue, keys, n_actions, lr=3e-4, gamma=0.99, tau=0.005):
        self.pi = actor.module[0].module  # the nn.Module inside ProbabilisticActor's TensorDictModule
        self.q = [copy.deepcopy(qvalue.module) for _ in range(2)]
        self.q_target = [copy.deepcopy(q) for q in self.q]
        self.log_alpha = torch.zeros((), requires_grad=True)
        params = [*self.pi.parameters(), *(p for q in self.q for p in q.parameters()), self.log_alpha]
        self.opt = torch.optim.Adam(params, lr=lr)
        self.keys, self.gamma, self.tau, self.target_entropy = keys, gamma, tau, -float(n_actions)

    def sample(self, obs):
        loc, scale = self.pi(*obs)
        u = loc + scale * torch.randn_like(loc)
        a = torch.tanh(u)
        log_prob = torch.distributions.Normal(loc, scale).log_prob(u) - torch.log1p(-a.pow(2) + 1e-6)
        return a, log_prob.sum(-1, keepdim=True)

    def update(self, batch):
        obs = [batch[k] for k in self.keys]
        nxt = [batch["next", k] for k in self.keys]
        a, r, done = batch["action"], batch["next", "reward"], batch["next", "terminated"].float()
        alpha = self.log_alpha.exp().detach()
        with torch.no_grad():
            a2, logp2 = self.sample(nxt)
            q_next = torch.min(*(q(*nxt, a2) for q in self.q_target)) - alpha * logp2
            y = r + self.gamma * (1 - done) * q_next
        q_loss = sum(((q(*obs, a) - y) ** 2).mean() for q in self.q)
        a_new, logp = self.sample(obs)
        for q in self.q:
            q.requires_grad_(False)
        actor_loss = (alpha * logp - torch.min(*(q(*obs, a_new) for q in self.q))).mean()
        for q in self.q:
            q.requires_grad_(True)
        alpha_loss = -(self.log_alpha * (logp.detach() + self.target_entropy)).mean()
        self.opt.zero_grad(set_to_none=True)
        (q_loss + actor_loss + alpha_loss).backward()
        self.opt.step()
        with torch.no_grad():
            for q, qt in zip(self.q, self.q_target):
                torch._foreach_lerp_(list(qt.parameters()), list(q.parameters()), self.tau)


def config_for(net: str, **budget) -> dict:
    cfg = OmegaConf.structured(TrainConfig)
    cfg.env.name, cfg.net.kind, cfg.device, cfg.progress = "walker2d", NetKind[net], "cpu", False
    for k, v in budget.items():
        cfg.budget[k] = v
    return cfg


def time_updates(fn, n):
    start = time.perf_counter()
    for _ in range(n):
        fn()
    return n / (time.perf_counter() - start)


def bench_update(net: str, updates: int, repeats: int) -> tuple[float, float]:
    torch.manual_seed(0)
    config = plain_config(config_for(net))
    agent = build(config, torch.device("cpu"))
    env, actor, loss, target, optimizer, buffer = (
        agent.env,
        agent.actor,
        agent.loss,
        agent.target,
        agent.optimizer,
        agent.buffer,
    )
    buffer.extend(env.rollout(2000, break_when_any_done=False).reshape(-1))
    keys = [EDGES, NODES, GLOBALS] if net == "gn" else ["observation"]
    plain = PlainSAC(actor, loss.qvalue_network, keys, env.action_spec.shape[-1])
    batches = [buffer.sample() for _ in range(8)]
    rl = lambda i=[0]: update(loss, target, optimizer, batches[(i.__setitem__(0, i[0] + 1) or i[0]) % 8])  # noqa: E731
    pt = lambda i=[0]: plain.update(batches[(i.__setitem__(0, i[0] + 1) or i[0]) % 8])  # noqa: E731
    time_updates(rl, 5), time_updates(pt, 5)  # warm-up
    a, b = [], []
    for _ in range(repeats):
        a.append(time_updates(rl, updates))
        b.append(time_updates(pt, updates))
    return statistics.median(a), statistics.median(b)


def bench_env_steps(frames: int, random_frames: int) -> tuple[float, float, float | None]:
    """Env-steps/s with updates of one MLP-SAC run: ``lrprl.sac.train`` (TorchRL SACLoss), the
    ensemble-of-one path ``lrprl-train`` takes, and SB3 (``None`` where it is not installed)."""
    cfg = config_for(
        "mlp", total_frames=frames, init_random_frames=random_frames, eval_every=0, checkpoint_every=0
    )
    cfg.sac.buffer_size = frames
    rates = []
    for trainer in (lambda d: train(cfg, d), lambda d: train_ensemble(cfg, {0: Path(d)})):
        with tempfile.TemporaryDirectory() as d:
            start = time.perf_counter()
            trainer(d)
            rates.append(frames / (time.perf_counter() - start))
    try:
        import gymnasium as gym
        from stable_baselines3 import SAC
    except ImportError:
        return *rates, None
    model = SAC(
        "MlpPolicy",
        gym.make("Walker2d-v5"),
        learning_starts=random_frames,
        batch_size=256,
        buffer_size=frames,
        policy_kwargs={"net_arch": [256, 256]},
        device="cpu",
        seed=0,
    )
    start = time.perf_counter()
    model.learn(total_timesteps=frames)
    return *rates, frames / (time.perf_counter() - start)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--updates", type=int, default=30)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--sb3", action="store_true", help="also time env-steps/s against Stable-Baselines3")
    parser.add_argument("--frames", type=int, default=3000)
    args = parser.parse_args()
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, batch 256, Walker2d-v5")
    print(f"{'net':<5}{'torchrl upd/s':>15}{'plain upd/s':>14}{'torchrl/plain':>15}{'overhead':>10}")
    for net in ("gn", "mlp"):
        rl, pt = bench_update(net, args.updates, args.repeats)
        print(f"{net:<5}{rl:>15.1f}{pt:>14.1f}{rl / pt:>15.2f}{pt / rl - 1:>10.0%}")
    if args.sb3:
        lone, one, sb3 = bench_env_steps(args.frames, args.frames // 3)
        print(f"MLP-SAC env-steps/s with updates ({args.frames} frames, {args.frames // 3} random):")
        print(f"  lrprl.sac.train (TorchRL SACLoss) {lone:.1f}, lrprl-train (ensemble of one) {one:.1f}")
        if sb3:
            print(f"  SB3 {sb3:.1f}; SACLoss/SB3 {lone / sb3:.2f}, ensemble-of-one/SB3 {one / sb3:.2f}")
        else:
            print("  SB3 not installed (make bench-sb3)")


if __name__ == "__main__":
    main()

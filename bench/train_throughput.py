"""Throughput of the SAC update on Walker2d: lrprl's (a stack of one, what ``lrprl-train`` runs
for a lone run), TorchRL's ``SACLoss`` and a plain PyTorch update, same nets.

    python bench/train_throughput.py [--updates 30] [--repeats 3] [--sb3]

All three use the same policy/Q modules, batch 256, Adam 3e-4, twin Q with Polyak targets and
automatic temperature; they are interleaved in blocks and the median block is reported. The plain
update is what a hand-written SAC (CleanRL style) does, so ``x/plain`` is the framework
overhead. With ``--sb3`` (and stable-baselines3 importable, e.g. from ``make bench-sb3``) it also
times env-steps/s with updates of ``lrprl-train``'s loop (MLP-SAC) against SB3's SAC on the same
budget.
"""

from __future__ import annotations

import argparse
import copy
import statistics
import tempfile
import time
from pathlib import Path

import torch
from ensemble_throughput import members, rate
from omegaconf import OmegaConf
from torchrl.objectives import SACLoss, SoftUpdate

from lrprl.nets.builders import obs_keys
from lrprl.runs.config import NetKind, TrainConfig
from lrprl.runs.run import plain_config
from lrprl.sac import train
from lrprl.sac.loop import Trainer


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


def bench_update(net: str, updates: int, repeats: int) -> tuple[float, float, float]:
    """Updates/s of lrprl's update step (K = 1), TorchRL's SACLoss and the plain update."""
    torch.manual_seed(0)
    config = plain_config(config_for(net))
    with tempfile.TemporaryDirectory() as root:
        (m,) = members(
            config | {"sac": config["sac"] | {"buffer_size": 10_000}}, 1, torch.device("cpu"), root
        )
        keys = obs_keys(net)
        trainer = Trainer([m], keys, torch.device("cpu"))
        loss = SACLoss(m.actor, _qvalue(net, m), num_qvalue_nets=2, target_entropy="auto", delay_qvalue=True)
        loss.make_value_estimator(gamma=0.99)
        target, optimizer = SoftUpdate(loss, tau=0.005), torch.optim.Adam(loss.parameters(), lr=3e-4)
        plain = PlainSAC(m.actor, _qvalue(net, m), keys, m.env.action_spec.shape[-1])
        batches = [m.buffer.sample() for _ in range(8)]
        i = [0]

        def batch():
            i[0] += 1
            return batches[i[0] % 8]

        def torchrl():
            out = loss(batch())
            optimizer.zero_grad()
            (out["loss_actor"] + out["loss_qvalue"] + out["loss_alpha"]).backward()
            optimizer.step()
            target.step()

        ours = lambda: rate(trainer, 1, torch.device("cpu"))  # noqa: E731
        pt = lambda: plain.update(batch())  # noqa: E731
        time_updates(ours, 5), time_updates(torchrl, 5), time_updates(pt, 5)  # warm-up
        a, b, c = [], [], []
        for _ in range(repeats):
            a.append(time_updates(ours, updates))
            b.append(time_updates(torchrl, updates))
            c.append(time_updates(pt, updates))
        trainer.collection.shutdown()
        m.finish("done")
    return statistics.median(a), statistics.median(b), statistics.median(c)


def _qvalue(net: str, m):
    """A Q net of the run's shape, as a TorchRL ``TensorDictModule`` (SACLoss twins it)."""
    from lrprl.nets.builders import build_qvalue

    shape = m.config["net"]
    return build_qvalue(
        net, m.env.entity_graph, m.env.action_spec, tuple(shape["gn_hidden"]), tuple(shape["mlp_hidden"])
    )


def bench_env_steps(frames: int, random_frames: int) -> tuple[float, float | None]:
    """Env-steps/s with updates of one MLP-SAC run: ``lrprl-train``'s loop, and SB3 (``None``
    where it is not installed)."""
    cfg = config_for(
        "mlp", total_frames=frames, init_random_frames=random_frames, eval_every=0, checkpoint_every=0
    )
    cfg.sac.buffer_size = frames
    rates = []
    with tempfile.TemporaryDirectory() as d:
        start = time.perf_counter()
        train(cfg, {0: Path(d)})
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
    print(
        f"{'net':<5}{'lrprl upd/s':>13}{'SACLoss upd/s':>15}{'plain upd/s':>13}{'lrprl/plain':>13}{'SACLoss/plain':>15}"
    )
    for net in ("gn", "mlp"):
        ours, rl, pt = bench_update(net, args.updates, args.repeats)
        print(f"{net:<5}{ours:>13.1f}{rl:>15.1f}{pt:>13.1f}{ours / pt:>13.2f}{rl / pt:>15.2f}")
    if args.sb3:
        one, sb3 = bench_env_steps(args.frames, args.frames // 3)
        print(f"MLP-SAC env-steps/s with updates ({args.frames} frames, {args.frames // 3} random):")
        print(f"  lrprl-train {one:.1f}")
        if sb3:
            print(f"  SB3 {sb3:.1f}; lrprl-train/SB3 {one / sb3:.2f}")
        else:
            print("  SB3 not installed (make bench-sb3)")


if __name__ == "__main__":
    main()

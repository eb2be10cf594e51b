"""Shared helpers: compose the real Hydra config the way lrprl-train does."""

import os
import subprocess
import sys

from hydra import compose, initialize_config_dir

from lrprl.apps.train import CONF_DIR
from lrprl.envs import ROBOTS as REGISTRY

CRAWLER = "lrprl_test_robots:Crawler-v0"  # a robot of the user's own, by gymnasium id (tests/robots/)
ROBOTS = [*REGISTRY, CRAWLER]  # every robot of the registry, and the user's

TINY = [
    "budget=smoke",
    "net.gn_hidden=[16,8]",
    "net.mlp_hidden=[32,32]",
    "sac.batch_size=32",
    "sac.buffer_size=5000",
    "sac.utd=0.25",  # a quarter update per frame: the tests check bookkeeping, not learning
    "progress=false",
    "device=cpu",
    "torch_threads=1",
]


def config(*overrides):
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        return compose("train", overrides=[*TINY, *overrides])


def train_cli(run_dir, *overrides, **kwargs):
    """Run the real ``lrprl-train`` console script in ``run_dir``."""
    exe = os.path.join(os.path.dirname(sys.executable), "lrprl-train")
    cmd = [exe, *TINY, *overrides, f"hydra.run.dir={run_dir}"]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, **kwargs)


def train_run(cfg, run_dir, on_eval=()):
    """One run trained by what ``lrprl-train`` calls (:func:`lrprl.sac.train_job`): its result."""
    from lrprl.sac import train_job

    (result,) = train_job(cfg, run_dir, on_eval_of=lambda config: list(on_eval)).values()
    return result


def sequential_rollouts(env, actor, episodes: int, max_steps: int = 10**7):
    """The oracle of :func:`lrprl.lrp.algorithm.rollout_states`: ``episodes`` deterministic
    episodes of ``actor`` (in its own dtype) one after another in ``env``, TorchRL's
    ``env.rollout`` each, concatenated."""
    import torch
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from lrprl.lrp.algorithm import InDtype

    dtype = next(actor.parameters()).dtype
    policy = actor if dtype == env.action_spec.dtype else InDtype(actor, env.action_spec.dtype)
    with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
        runs = [env.rollout(max_steps, policy, break_when_any_done=True) for _ in range(episodes)]
    return torch.cat(runs, 0)

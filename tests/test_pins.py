"""The private names of other libraries lrprl uses, each pinned at its use site (a comment naming
the version it was checked against): each test fails in one line naming the library, the name
and the lrprl module that reads it, should an upgrade move it."""

from importlib.metadata import version

import gymnasium as gym
import pytest
import torch
from tensordict import TensorDict

from lrprl.envs import make_env, snapshot

pytestmark = pytest.mark.fast


def pinned(ok: bool, library: str, checked: str, name: str, used_by: str):
    if not ok:
        pytest.fail(
            f"{library} {version(library)} (pinned at {checked}) moved {name}, which {used_by} reads",
            pytrace=False,
        )


def test_gym_wrapper_keeps_the_gymnasium_env_as_env():
    env = make_env("walker2d")
    inner = getattr(env.base_env, "_env", None)
    pinned(isinstance(inner, gym.Env), "torchrl", "0.15.0", "GymWrapper._env", "lrprl.envs.snapshot.gym_env")
    assert snapshot.gym_env(env).unwrapped.model is not None


def test_time_limit_counts_in_elapsed_steps():
    env = gym.make("Walker2d-v5")
    env.reset(seed=0)
    env.step(env.action_space.sample())
    limit = env
    while not isinstance(limit, gym.wrappers.TimeLimit):
        limit = limit.env
    ok = getattr(limit, "_elapsed_steps", None) == 1
    pinned(ok, "gymnasium", "1.4.0", "TimeLimit._elapsed_steps", "lrprl.envs.snapshot")


def test_lazy_tensor_storage_holds_its_rows_as_a_tensordict():
    from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

    buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(4))
    buffer.extend(TensorDict({"x": torch.arange(3.0)}, batch_size=[3]))
    data = getattr(buffer.storage, "_storage", None)
    ok = isinstance(data, TensorDict) and torch.equal(data.get("x")[:3], torch.arange(3.0))
    pinned(ok, "torchrl", "0.15.0", "LazyTensorStorage._storage", "lrprl.sac.loop (sampling)")


def test_a_loss_module_tells_its_target_updater_in_has_update_associated():
    from torch import nn
    from torchrl.objectives import LossModule, SoftUpdate

    class Loss(LossModule):  # what convert_to_functional records for a target network
        def __init__(self):
            super().__init__()
            self.convert_to_functional(nn.Linear(2, 1), "qvalue_network", create_target_params=True)

    loss = Loss()
    before = dict(getattr(loss, "_has_update_associated", {}))
    SoftUpdate(loss, tau=0.1)
    ok = before == {"qvalue_network": False} and loss._has_update_associated == {"qvalue_network": True}
    pinned(ok, "torchrl", "0.15.0", "LossModule._has_update_associated", "lrprl.sac.loss.StackedSACLoss")


def test_a_collector_carries_the_step_in_progress():
    from torchrl.collectors import Collector

    env = make_env("fetch_reach", seed=0)
    collector = Collector(env, None, frames_per_batch=4, total_frames=8)
    try:
        next(iter(collector))
        carrier = getattr(collector, "_carrier", None)
        ok = isinstance(carrier, TensorDict) and "observation" in carrier.keys()
    finally:
        collector.shutdown()
    pinned(ok, "torchrl", "0.15.0", "Collector._carrier", "lrprl.sac.collection (resume mid-episode)")


def test_the_basic_sweeper_splits_overrides_into_jobs():
    from hydra.core.override_parser.overrides_parser import OverridesParser

    try:
        from hydra._internal.core_plugins.basic_sweeper import BasicSweeper

        parsed = OverridesParser.create().parse_overrides(["seed=0,1", "net=gn,mlp"])
        jobs = [job for batch in BasicSweeper.split_arguments(parsed, None) for job in batch]
        ok = len(jobs) == 4
    except (ImportError, AttributeError, TypeError):
        ok = False
    pinned(ok, "hydra-core", "1.3.8", "hydra._internal…BasicSweeper.split_arguments", "lrprl.runs.sweep")

"""What a training job asks a scheduler for: memory for its replay buffers.

A job trains ``ensemble.size`` × max(1, |``ensemble.settings``|) runs; each run's replay buffer
(a ``LazyTensorStorage``) takes its whole capacity at the first write, ``buffer_size`` rows of
the transition SAC stores (:func:`lrprl.sac.loss.batch_keys`). So a job needs::

    mem = base + runs × (per_run + buffer_size × row_bytes)

``row_bytes`` is measured, not guessed: the bytes per row of the trainer's kind of replay
buffer (``TensorDictReplayBuffer`` over ``LazyTensorStorage``) once it holds the robot's fake
transition — the stored keys and what the buffer adds to them (its row index). ``base`` covers the interpreter, torch and MuJoCo; ``per_run`` a run's envs and networks.
"""

from __future__ import annotations

import math

GIB = 2**30


def row_bytes(env: str, net: str, gravity_compensation=False, include_rootx=False, critic=None) -> int:
    """Bytes of one stored transition for ``env`` with ``net`` (``gn`` | ``mlp``) and its critic
    (``critic``, default the same kind: a GN actor with an MLP critic stores both observations)."""
    from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

    from lrprl.envs import make_env
    from lrprl.nets.builders import obs_keys
    from lrprl.sac.loss import batch_keys

    obs = "graph" if net == "gn" else "flat"
    built = make_env(env, obs=obs, gravity_compensation=gravity_compensation, include_rootx=include_rootx)
    try:
        keys = list(dict.fromkeys(obs_keys(net) + obs_keys(critic or net)))
        rows = built.fake_tensordict().select(*batch_keys(keys)).expand(2).clone()
    finally:
        built.close()
    buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(2))
    buffer.extend(rows)
    return int(buffer.storage._storage.bytes()) // 2


def job_mem_gb(config: dict, base_gb: float = 2.0, per_run_gb: float = 0.25) -> int:
    """Whole GiB a job of ``config`` (plain dict) needs: the module docstring's ``mem``."""
    env, ensemble = config["env"], config.get("ensemble") or {}
    runs = int(ensemble.get("size", 1)) * max(1, len(ensemble.get("settings") or []))
    row = row_bytes(
        env["name"],
        config["net"]["kind"],
        env.get("gravity_compensation", False),
        env.get("include_rootx", False),
        config["net"].get("critic"),
    )
    buffers = runs * int(config["sac"]["buffer_size"]) * row / GIB
    return math.ceil(base_gb + runs * per_run_gb + buffers)

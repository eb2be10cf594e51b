"""The complete state of a running env, for a resume that continues bit for bit.

A TorchRL env built by :func:`lrprl.envs.make_env` wraps a gymnasium MuJoCo env. What the next
step depends on, beyond the observation the collector carries: MuJoCo's integration state
(``mj_getState(mjSTATE_INTEGRATION)``: time, qpos, qvel, act, the solver's warm start, controls,
applied forces), the env's random generator (reset noise, goals), the time limit's step count
and the task's goal. :func:`snapshot` returns them as tensors and plain data (checkpoint-safe,
loadable with ``weights_only=True``); :func:`restore` puts them back.
"""

from __future__ import annotations

import json

import gymnasium as gym
import mujoco
import numpy as np
import torch

STATE = mujoco.mjtState.mjSTATE_INTEGRATION


def gym_env(env) -> gym.Env:
    """The gymnasium env (with its wrappers; a ``SyncVectorEnv`` for a batched env) that a TorchRL
    env of :mod:`lrprl.envs.factory` wraps: ``TransformedEnv`` → ``GymWrapper`` → gymnasium."""
    # pinned: torchrl 0.15.0 — GymWrapper keeps the wrapped env as ``_env``, with no public
    # accessor (tests/test_pins.py fails in one line if an upgrade moves it)
    return env.base_env._env


def _time_limit(env: gym.Env) -> gym.wrappers.TimeLimit | None:
    while isinstance(env, gym.Wrapper):
        if isinstance(env, gym.wrappers.TimeLimit):
            return env
        env = env.env
    return None


def snapshot(env) -> dict:
    """Everything the env's next step depends on (see the module docstring)."""
    genv = gym_env(env)
    u = genv.unwrapped
    state = np.empty(mujoco.mj_stateSize(u.model, STATE))
    mujoco.mj_getState(u.model, u.data, state, STATE)
    limit = _time_limit(genv)
    out = {
        "mujoco": torch.from_numpy(state),
        "rng": json.dumps(u.np_random.bit_generator.state),
        # pinned: gymnasium 1.4.0 — TimeLimit counts in ``_elapsed_steps``, read and written with
        # no public accessor (tests/test_pins.py)
        "elapsed_steps": -1 if limit is None or limit._elapsed_steps is None else int(limit._elapsed_steps),
    }
    if hasattr(u, "goal"):
        out["goal"] = torch.as_tensor(np.asarray(u.goal))
    return out


def restore(env, saved: dict) -> None:
    """Put a :func:`snapshot` back into ``env`` (built with the same arguments)."""
    genv = gym_env(env)
    u = genv.unwrapped
    mujoco.mj_setState(u.model, u.data, saved["mujoco"].numpy(), STATE)
    mujoco.mj_forward(u.model, u.data)
    u.np_random.bit_generator.state = json.loads(saved["rng"])
    limit = _time_limit(genv)
    if limit is not None and saved["elapsed_steps"] >= 0:
        limit._elapsed_steps = saved["elapsed_steps"]  # (pinned above)
    if "goal" in saved:
        u.goal = saved["goal"].numpy().copy()

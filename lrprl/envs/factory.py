"""One factory for every environment of the paper, ablations included."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torchrl.data import Unbounded
from torchrl.envs import (
    Compose,
    DoubleToFloat,
    GymWrapper,
    RewardSum,
    StepCounter,
    TransformedEnv,
    default_info_dict_reader,
)

from lrprl.envs.entities import GOAL
from lrprl.envs.options import EnvOptions
from lrprl.envs.robots import make_gym, robot_spec
from lrprl.envs.snapshot import gym_env
from lrprl.envs.transforms import OccludeEntities, ToGraph, ZeroTorque, lock_joints


def make_env(
    env: EnvOptions | str, *, seed: int | None = None, device: str | torch.device = "cpu", **options
) -> TransformedEnv:
    """The TorchRL env of ``env`` (an :class:`EnvOptions`, or a robot's name with its fields as
    keywords: ``make_env("walker2d", obs="graph", block=["foot"])``), seeded if ``seed`` is given.

    The returned env carries ``env.entity_graph``: the (possibly occluded) graph it observes.
    """
    env = EnvOptions.of(env, **options)
    zeroed = [env.graph.action_names.index(j) for j in env.block] if env.block_mode == "zero_torque" else []
    out = _wrap(GymWrapper(make_gym_env(env), device=device), env, [env.occlude], [zeroed])
    if seed is not None:
        out.set_seed(seed)
    return out


def make_gym_env(env: EnvOptions | str, **options):
    """The gymnasium env that :func:`make_env` wraps, without TorchRL's wrapper and transforms (what
    :func:`batch_envs` steps, where only each row's simulator is needed): the robot's env, its
    ``lock`` / ``lock_at_zero`` blocked joints locked in its model."""
    env = EnvOptions.of(env, **options)
    robot, graph = robot_spec(env.robot), env.graph
    gym_env = make_gym(robot.name, **env.robot_options())
    if env.block and env.block_mode in ("lock", "lock_at_zero"):
        model = gym_env.unwrapped.model
        joints = [int(model.actuator_trnid[graph.action_names.index(j), 0]) for j in env.block]
        reset_pose = gym_env.unwrapped.init_qpos  # gymnasium's MujocoEnv and FetchReachJoint alike
        centers = [reset_pose[model.jnt_qposadr[j]] for j in joints] if env.block_mode == "lock" else None
        lock_joints(model, joints, centers, armature=robot.lock_armature)
    return gym_env


def _wrap(base, env: EnvOptions, occlude: list, zeroed: list):
    """``base`` (a ``GymWrapper``) with the transforms of a setting: float32, step count, episode
    return, zero-torque blocking, occlusion, the graph. ``occlude`` and ``zeroed`` hold one entry
    per row of ``base`` (one for a lone env); rows that differ get per-row transforms."""
    graph = env.graph
    if GOAL in graph.entities:  # a goal-reaching task reports is_success
        base.set_info_dict_reader(
            default_info_dict_reader(
                ["is_success"], spec=[Unbounded(shape=base.batch_size, dtype=torch.bool, device=base.device)]
            )
        )
    transforms = [DoubleToFloat(), StepCounter(), RewardSum()]
    if any(zeroed):
        same = all(z == zeroed[0] for z in zeroed)
        transforms.append(
            ZeroTorque(zeroed[0]) if same else ZeroTorque.per_row(zeroed, len(graph.action_names))
        )
    if any(occlude):
        same = len(set(occlude)) == 1
        transforms.append(
            OccludeEntities(graph, occlude[0]) if same else OccludeEntities.per_row(graph, occlude)
        )
    observed = graph.without(occlude[0])
    if env.obs == "graph":
        transforms.append(ToGraph(observed))
    out = TransformedEnv(base, Compose(*transforms))
    out.entity_graph = observed
    return out


def batch_envs(envs: Sequence, options: Sequence[EnvOptions], device="cpu") -> TransformedEnv:
    """One TorchRL env of batch ``[K]`` that steps the given envs' own gymnasium envs together.

    ``envs[k]`` was built by ``make_env(options[k])`` (or is the gymnasium env
    ``make_gym_env(options[k])``, which ``make_env`` would wrap). The gymnasium envs (their models with any
    locked joints, their random generators, their time limits) are the very objects ``envs[k]``
    wraps, stepped by a gymnasium ``SyncVectorEnv`` without auto-reset (TorchRL resets the rows
    that are done, as it resets a lone env), under one copy of the transforms: one TorchRL step
    for K envs instead of K. Row ``k`` then follows exactly the trajectory ``envs[k]`` would
    (tested), and :mod:`lrprl.envs.snapshot` of ``envs[k]`` still reads and writes its state.

    Members may differ in their blocked joints and, for flat observations, in the entities they
    occlude (as many dims each); anything else must be equal (``ValueError``).
    """
    import gymnasium as gym

    first = options[0]
    if any(o.without_setting() != first.without_setting() for o in options):
        raise ValueError(f"batch_envs: members differ beyond their settings: {first} vs {options}")
    occlude = [o.occlude for o in options]
    if len({len(OccludeEntities.kept_dims(first.graph, o)) for o in occlude}) > 1 or (
        first.obs == "graph" and len(set(occlude)) > 1
    ):
        raise ValueError("batch_envs: members' observations differ in shape")
    zeroed = [  # (locked joints live in each member's own model)
        [first.graph.action_names.index(j) for j in o.block] if o.block_mode == "zero_torque" else []
        for o in options
    ]
    vector = gym.vector.SyncVectorEnv(
        [lambda e=e: gym_env(e) if isinstance(e, TransformedEnv) else e for e in envs],
        autoreset_mode=gym.vector.AutoresetMode.DISABLED,
    )
    base = GymWrapper(vector, device=device)
    return _wrap(base, first, occlude, zeroed)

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

from lrprl.envs.entities import GOAL, EntityGraph
from lrprl.envs.names import validate
from lrprl.envs.robots import make_gym, robot_spec
from lrprl.envs.transforms import OccludeEntities, ToGraph, ZeroTorque, lock_joints


def make_env(
    env: str,
    obs: str = "flat",
    occlude: Sequence[str] = (),
    block: Sequence[str] = (),
    block_mode: str = "lock",
    seed: int | None = None,
    device: str | torch.device = "cpu",
    max_episode_steps: int | None = None,
    gravity_compensation: bool = False,
    include_rootx: bool = False,
) -> TransformedEnv:
    """Build the TorchRL env for ``env`` (a registry robot, by name or id, or any gymnasium MuJoCo id).

    Args:
        obs: ``flat`` (``"observation"``) or ``graph`` (adds the ``"graph"`` keys, see :class:`ToGraph`).
        occlude: entities whose dims are removed from the observation.
        block: joints (action elements, by entity name) that are blocked.
        block_mode: ``lock`` (range locked in the model at the joint's reset angle: broken where
            it stands), ``lock_at_zero`` (locked at 0, as the authors' code; on the tucked Fetch arm
            the limit snaps the joint to 0 within a few steps) or ``zero_torque`` (their action
            element is sent as 0).
        max_episode_steps: override the gymnasium time limit (e.g. the authors' 200-step Walker).
        gravity_compensation: FetchReachJoint only; MuJoCo ``gravcomp`` on the arm bodies.
        include_rootx: locomotion robots; the root also observes its absolute position (Walker2d:
            the authors' 18-dim observation; torso edge ``[x, z, θ, ẋ, ż, θ̇]``).

    The returned env carries ``env.entity_graph``: the (possibly occluded) graph it observes.
    """
    graph, occlude, block = validate(env, obs, occlude, block, block_mode, include_rootx)
    gym_env = _gym_env(env, graph, block, block_mode, max_episode_steps, gravity_compensation, include_rootx)
    zeroed = [graph.action_names.index(j) for j in block] if block and block_mode == "zero_torque" else []
    out = _wrap(GymWrapper(gym_env, device=device), graph, obs, [occlude], [zeroed])
    if seed is not None:
        out.set_seed(seed)
    return out


def make_gym_env(
    env: str,
    obs: str = "flat",
    occlude: Sequence[str] = (),
    block: Sequence[str] = (),
    block_mode: str = "lock",
    max_episode_steps: int | None = None,
    gravity_compensation: bool = False,
    include_rootx: bool = False,
):
    """The gymnasium env that ``make_env`` (same arguments) wraps, without TorchRL's wrapper and
    transforms: what :func:`batch_envs` steps, where only the simulator of each row is needed."""
    graph, occlude, block = validate(env, obs, occlude, block, block_mode, include_rootx)
    return _gym_env(env, graph, block, block_mode, max_episode_steps, gravity_compensation, include_rootx)


def _gym_env(env, graph, block, block_mode, max_episode_steps, gravity_compensation, include_rootx):
    """The robot's gymnasium env, its ``lock`` / ``lock_at_zero`` blocked joints locked in its model."""
    robot = robot_spec(env)
    gym_env = make_gym(robot.name, include_rootx, gravity_compensation, max_episode_steps)
    if block and block_mode in ("lock", "lock_at_zero"):
        model = gym_env.unwrapped.model
        joints = [int(model.actuator_trnid[graph.action_names.index(j), 0]) for j in block]
        reset_pose = gym_env.unwrapped.init_qpos  # gymnasium's MujocoEnv and FetchReachJoint alike
        centers = [reset_pose[model.jnt_qposadr[j]] for j in joints] if block_mode == "lock" else None
        lock_joints(model, joints, centers, armature=robot.lock_armature)
    return gym_env


def _wrap(base, graph: EntityGraph, obs: str, occlude: list, zeroed: list):
    """``base`` (a ``GymWrapper``) with the transforms of a setting: float32, step count, episode
    return, zero-torque blocking, occlusion, the graph. ``occlude`` and ``zeroed`` hold one entry
    per row of ``base`` (one for a lone env); rows that differ get per-row transforms."""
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
    if obs == "graph":
        transforms.append(ToGraph(observed))
    out = TransformedEnv(base, Compose(*transforms))
    out.entity_graph = observed
    return out


def batch_envs(envs: Sequence, kwargs: Sequence[dict], device="cpu") -> TransformedEnv:
    """One TorchRL env of batch ``[K]`` that steps the given envs' own gymnasium envs together.

    ``envs[k]`` was built by ``make_env(**kwargs[k])`` (or is the gymnasium env
    ``make_gym_env(**kwargs[k])``, which ``make_env`` would wrap). The gymnasium envs (their models with any
    locked joints, their random generators, their time limits) are the very objects ``envs[k]``
    wraps, stepped by a gymnasium ``SyncVectorEnv`` without auto-reset (TorchRL resets the rows
    that are done, as it resets a lone env), under one copy of the transforms: one TorchRL step
    for K envs instead of K. Row ``k`` then follows exactly the trajectory ``envs[k]`` would
    (tested), and :mod:`lrprl.envs.snapshot` of ``envs[k]`` still reads and writes its state.

    Members may differ in their blocked joints and, for flat observations, in the entities they
    occlude (as many dims each); anything else must be equal (``ValueError``).
    """
    import gymnasium as gym

    setting = ("occlude", "block", "block_mode", "seed")
    first = {k: v for k, v in kwargs[0].items() if k not in setting}
    for kw in kwargs:
        if {k: v for k, v in kw.items() if k not in setting} != first:
            raise ValueError(f"batch_envs: members differ beyond their settings: {first} vs {kw}")
    graphs = [validate(kw["env"], kw.get("obs", "flat"), kw.get("occlude", ()), kw.get("block", ()),
                       kw.get("block_mode", "lock"), kw.get("include_rootx", False)) for kw in kwargs]  # fmt: skip
    graph = graphs[0][0]
    occlude = [g[1] for g in graphs]
    if len({len(OccludeEntities.kept_dims(graph, o)) for o in occlude}) > 1 or (
        first.get("obs") == "graph" and len(set(occlude)) > 1
    ):
        raise ValueError("batch_envs: members' observations differ in shape")
    zeroed = [  # (locked joints live in each member's own model)
        [graph.action_names.index(j) for j in g[2]] if kw.get("block_mode") == "zero_torque" else []
        for g, kw in zip(graphs, kwargs)
    ]
    vector = gym.vector.SyncVectorEnv(
        [lambda e=e: e.base_env._env if isinstance(e, TransformedEnv) else e for e in envs],
        autoreset_mode=gym.vector.AutoresetMode.DISABLED,
    )
    base = GymWrapper(vector, device=device)
    return _wrap(base, graph, first.get("obs", "flat"), occlude, zeroed)

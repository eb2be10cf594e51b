"""The robot registry: every robot lrprl knows, each described once.

A :class:`Robot` says how to build its gymnasium env (the id, fixed kwargs, the options an env
config may set) and how its flat observation maps onto the simulator's state (its *layout*).
Everything else — the entities, the graph, which entity each action drives — is derived from
the MuJoCo model by :func:`lrprl.envs.entities.resolve`, never typed in. Adding a robot is one
entry in :data:`ROBOTS` and one ``conf/env/<name>.yaml`` (docs/robots.md).

Any other gymnasium MuJoCo env is a robot too, by its id (``env=gym env.name=<id>``; an id
``module:Env-v0`` imports ``module`` first, as ``gymnasium.make`` does). Its layout is
gymnasium's ``observation_structure`` where the env declares one that accounts for the whole
observation; otherwise the observation is replaced by the simulator's state ``[qpos, qvel]``
(:class:`SimulatorState`), whose layout is known by construction.

Layouts (``Robot.layout``):

* ``structure`` — gymnasium's MuJoCo envs (v5): ``obs = [qpos[k:], qvel, cfrc_ext[1:]]`` with
  ``k = observation_structure["skipped_qpos"]`` and the contact forces (6 per body, bodies 1…)
  only where the env includes them;
* ``declared`` — the env says where each joint is (``qpos_obs_index``, ``qvel_obs_index``,
  ``goal_obs_indices``: the joint-torque FetchReach);
* ``state`` — the observation is ``[qpos, qvel]`` (:class:`SimulatorState`);
* ``auto`` — ``structure`` where it covers the observation, else ``state`` (a user's env).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np

import lrprl.envs.fetch_reach_joint  # noqa: F401  (registers lrprl/FetchReachJoint-v0)

LAYOUTS = ("structure", "declared", "state", "auto")
CFRC_PER_BODY = 6  # MuJoCo's cfrc_ext: a 6-D spatial force per body
OPTIONS = ("include_rootx", "gravity_compensation")  # the env config's robot options


@dataclass(frozen=True)
class Layout:
    """Where the simulator's state sits in the flat observation.

    ``qpos(adr)`` / ``qvel(adr)``: the observation index of ``qpos[adr]`` / ``qvel[adr]`` (``None``
    when not observed); ``bodies[b]``: further indices that describe body ``b`` (its contact
    forces); ``globals[name]``: indices of a global entity (the goal)."""

    qpos: Callable[[int], int | None]
    qvel: Callable[[int], int | None]
    bodies: Mapping[int, tuple[int, ...]] = field(default_factory=dict)
    globals: Mapping[str, tuple[int, ...]] = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class Robot:
    """One registry entry.

    Attributes:
        name: the short name (``conf/env/<name>.yaml``, the run directories).
        env_id: the gymnasium id.
        kwargs: fixed ``gymnasium.make`` kwargs.
        options: env config key (:data:`OPTIONS`) → the ``gymnasium.make`` kwargs of its value;
            a robot without the key rejects it when set.
        layout: see the module docstring.
        naming: an entity is named after its link's ``body`` or, for a link moved by one hinge
            or slide, after that ``joint`` (an unnamed body always takes its joint's name).
        strip: prefix and suffix removed from the model's names (``robot0:`` … ``_link``).
        camera: ``(lookat, distance, azimuth, elevation)`` of the video; ``lookat=None`` tracks
            the root body.
        lock_armature: rotor inertia added to a locked joint (block mode ``lock``). MuJoCo's
            stiffest joint limit has a time constant of two timesteps; with a 0.01 s step and
            light links (HalfCheetah, a user's robot) that lets a locked joint swing 0.05–0.15
            rad under maximal torques, and the added inertia of a joint that does not move holds
            it (≤ 0.02 rad, tests/test_transforms.py). 0 for the paper's two robots, whose locks
            hold within 0.01 rad without it and whose committed results were made so.
    """

    name: str
    env_id: str
    kwargs: Mapping[str, object] = field(default_factory=dict)
    options: Mapping[str, Callable[[object], dict]] = field(default_factory=dict)
    layout: str = "structure"
    naming: str = "body"
    strip: tuple[str, str] = ("", "")
    camera: tuple = (None, 3.0, 90.0, -10.0)
    lock_armature: float = 2.0

    def layout_of(self, env: gym.Env) -> Layout:
        """The :class:`Layout` of ``env`` (this robot's env, built by :func:`make_gym`)."""
        u = env.unwrapped
        kind = self.layout_kind(env)
        if kind == "declared":
            goal = tuple(u.goal_obs_indices())
            return Layout(u.qpos_obs_index, u.qvel_obs_index, globals={"goal": goal} if goal else {})
        if kind == "state":
            nq = u.model.nq
            return Layout(lambda a: a, lambda a: nq + a)
        s = u.observation_structure
        skip, nq_obs, nv = s.get("skipped_qpos", 0), s["qpos"], s["qvel"]
        bodies = {}
        if s.get("cfrc_ext"):
            start = nq_obs + nv
            for b in range(1, u.model.nbody):
                first = start + CFRC_PER_BODY * (b - 1)
                bodies[b] = tuple(range(first, first + CFRC_PER_BODY))
        return Layout(lambda a: a - skip if a >= skip else None, lambda a: nq_obs + a, bodies)

    def layout_kind(self, env: gym.Env) -> str:
        """This entry's layout, ``auto`` decided on ``env`` (a :class:`SimulatorState` is ``state``)."""
        if self.layout != "auto":
            return self.layout
        if isinstance(env, SimulatorState):
            return "state"
        return "structure" if _structure_covers(env.unwrapped, env.observation_space.shape[0]) else "state"

    def wrap(self, env: gym.Env) -> gym.Env:
        """``env`` as the robot observes it: :class:`SimulatorState` where the layout is ``state``."""
        return SimulatorState(env) if self.layout_kind(env) == "state" else env


class SimulatorState(gym.ObservationWrapper):
    """The observation replaced by the simulator's state: ``o = [qpos, qvel]`` (``nq + nv`` dims),
    for an env whose own observation has no known layout."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        m = env.unwrapped.model
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (m.nq + m.nv,), np.float64)

    def observation(self, observation):
        d = self.env.unwrapped.data
        return np.concatenate([d.qpos, d.qvel])


def _structure_covers(u, obs_dim: int) -> bool:
    s = getattr(u, "observation_structure", None)
    if (
        not isinstance(s, dict)
        or not {"qpos", "qvel"} <= set(s)
        or set(s) - {"skipped_qpos", "qpos", "qvel", "cfrc_ext"}
    ):
        return False
    return s["qpos"] + s["qvel"] + s.get("cfrc_ext", 0) == obs_dim


def _require_mujoco(name: str, env: gym.Env) -> None:
    import mujoco

    u = env.unwrapped
    if not isinstance(getattr(u, "model", None), mujoco.MjModel):
        raise ValueError(f"env {name!r} is not a MuJoCo env: its unwrapped env has no MjModel `model`")
    if u.model.njnt == 0:
        raise ValueError(f"env {name!r} has no joints in its MuJoCo model: no entity to build a graph from")
    if u.model.nu == 0:
        raise ValueError(f"env {name!r} has no actuators in its MuJoCo model: no joint for a policy to drive")


def _observe_root_position(on) -> dict:
    """gymnasium's locomotion envs: also observe the root's absolute x (and y) position."""
    return {"exclude_current_positions_from_observation": not on}


def _gravity_compensation(on) -> dict:
    return {"gravity_compensation": bool(on)}


LOCOMOTION = {"include_rootx": _observe_root_position}

ROBOTS: dict[str, Robot] = {
    r.name: r
    for r in (
        Robot("walker2d", "Walker2d-v5", options=LOCOMOTION, lock_armature=0.0),
        Robot(
            "fetch_reach",
            "lrprl/FetchReachJoint-v0",
            options={"gravity_compensation": _gravity_compensation},
            layout="declared",
            strip=("robot0:", "_link"),
            camera=((1.25, 0.75, 0.55), 1.9, 150.0, -18.0),
            lock_armature=0.0,
        ),
        Robot("hopper", "Hopper-v5", options=LOCOMOTION),
        Robot("half_cheetah", "HalfCheetah-v5", options=LOCOMOTION, camera=(None, 4.0, 90.0, -10.0)),
        # the joints' state only, as the authors' Ant graph; the contact forces map onto the
        # bodies' entities where an entry sets include_cfrc_ext_in_observation=True
        Robot(
            "ant",
            "Ant-v5",
            kwargs={"include_cfrc_ext_in_observation": False},
            options=LOCOMOTION,
            naming="joint",
            camera=(None, 5.0, 90.0, -30.0),
        ),
    )
}


def robot_spec(name: str) -> Robot:
    """The registry entry of ``name`` (a short name such as ``walker2d`` or its gymnasium id), or
    a :class:`Robot` of layout ``auto`` for any other registered gymnasium id; a ``ValueError``
    listing the registry otherwise."""
    for robot in ROBOTS.values():
        if name in (robot.name, robot.env_id):
            return robot
    if name == "gym":
        raise ValueError(
            "env=gym takes the env's gymnasium id: env.name=<id> (module:Env-v0 imports module first)"
        )
    if _gym_spec(name) is not None:
        return Robot(name, name, layout="auto")
    valid = ", ".join(f"{r.name} ({r.env_id})" for r in ROBOTS.values())
    raise ValueError(
        f"unknown env {name!r}; valid envs: {valid}, or the id of any registered gymnasium MuJoCo env "
        "(module:Env-v0 imports module first)"
    )


def _gym_spec(env_id: str):
    module, _, name = env_id.rpartition(":")
    if module:
        try:
            importlib.import_module(module)
        except Exception as e:  # ImportError, and a module that fails as it runs (SyntaxError, …)
            raise ValueError(f"env {env_id!r}: cannot import {module!r} ({type(e).__name__}: {e})") from None
    try:
        return gym.spec(name)
    except gym.error.Error:
        return None


def check_options(robot: Robot, **options) -> None:
    """Refuse an option (``include_rootx=True``, …) set for a robot the registry gives none."""
    for key, value in options.items():
        if value and key not in robot.options:
            having = ", ".join(r.name for r in ROBOTS.values() if key in r.options)
            raise ValueError(f"{key} applies to {having} only")


def make_gym(
    name: str,
    include_rootx: bool = False,
    gravity_compensation: bool = False,
    max_episode_steps: int | None = None,
) -> gym.Env:
    """The gymnasium env of a robot, its options checked against the registry entry.

    ``include_rootx`` (locomotion robots): observe the root's absolute position too, via
    gymnasium's ``exclude_current_positions_from_observation=False`` (Walker2d: the authors'
    18-dim observation). ``gravity_compensation`` (fetch_reach): MuJoCo ``gravcomp`` on the arm.
    """
    robot = robot_spec(name)
    kwargs = dict(robot.kwargs)
    if max_episode_steps:
        kwargs["max_episode_steps"] = max_episode_steps
    options = {"include_rootx": include_rootx, "gravity_compensation": gravity_compensation}
    check_options(robot, **options)
    for key, value in options.items():
        if key in robot.options:
            kwargs.update(robot.options[key](value))
    try:
        env = gym.make(robot.env_id, **kwargs)
    except (
        OSError,
        ValueError,
        TypeError,
    ) as e:  # a robot of the user's whose MJCF file is missing or broken
        raise ValueError(f"env {robot.env_id!r} cannot be built: {type(e).__name__}: {e}") from None
    _require_mujoco(robot.name, env)
    return robot.wrap(env)

"""Entity specs: each robot described once, in the paper's words.

An *entity* is a part of the robot the explanation talks about. Most entities are a body's link to
its parent (the joint(s) on that link): its observation dims are the ``[q, q̇]`` of those joints and,
if a joint is actuated, it owns that action element (a *joint* in the paper's action-space sense).
The goal of FetchReach is a *global* entity. Everything numeric — observation indices, action
indices, the body tree — is derived from the MuJoCo model, never typed in.

Graph (Battaglia et al. GN input, as in the authors' code): one node per body on the entity links,
one directed edge per entity link, child body = sender, parent body = receiver. Edge features are
``[q..., q̇...]`` of that link's observed joints, zero-padded to the widest edge; node features are
empty; global features are the goal (or empty). Nodes and edges are in spec order (deterministic).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import cache

import gymnasium as gym
import numpy as np

from lrprl.envs.fetch_reach_joint import ARM_JOINTS


@dataclass(frozen=True)
class Entity:
    """A robot part: the link from ``body`` to its parent body."""

    name: str
    body: str


@dataclass(frozen=True)
class RobotSpec:
    """The declarative description of one robot/environment."""

    name: str
    env_id: str
    entities: tuple[Entity, ...]
    goal: bool = False  # a global "goal" entity (its dims come from the env's observation layout)


WALKER2D = RobotSpec(
    name="walker2d",
    env_id="Walker2d-v5",
    entities=tuple(
        Entity(n, n) for n in ("torso", "thigh", "leg", "foot", "thigh_left", "leg_left", "foot_left")
    ),
)

FETCH_REACH = RobotSpec(
    name="fetch_reach",
    env_id="lrprl/FetchReachJoint-v0",
    entities=tuple(Entity(n, f"robot0:{n}_link") for n in ARM_JOINTS),
    goal=True,
)

ROBOTS: dict[str, RobotSpec] = {r.name: r for r in (WALKER2D, FETCH_REACH)}
GOAL = "goal"


def robot_spec(name: str) -> RobotSpec:
    """Look a robot up by short name (``walker2d``) or gymnasium id (``Walker2d-v5``)."""
    for robot in ROBOTS.values():
        if name in (robot.name, robot.env_id):
            return robot
    valid = ", ".join(f"{r.name} ({r.env_id})" for r in ROBOTS.values())
    raise ValueError(f"unknown env {name!r}; valid envs: {valid}")


@dataclass(frozen=True)
class EntityGraph:
    """A robot's entities resolved against its MuJoCo model and observation layout.

    Attributes:
        entities: entity names, links in spec order, then ``goal`` if present.
        obs_indices: entity → indices into the flat observation.
        action_names: one per action element, the entity whose joint the actuator drives.
        nodes: body names; ``senders[k] → receivers[k]`` is edge k (child → parent).
        edge_entities: the entity of each edge.
        edge_index: ``[E, F]`` flat-observation index of each edge feature, ``-1`` = zero padding.
        global_index: flat-observation indices of the global features.
        obs_dim: length of the flat observation.
    """

    robot: str
    entities: tuple[str, ...]
    obs_indices: dict[str, tuple[int, ...]]
    action_names: tuple[str, ...]
    nodes: tuple[str, ...]
    senders: tuple[int, ...]
    receivers: tuple[int, ...]
    edge_entities: tuple[str, ...]
    edge_index: np.ndarray = field(repr=False)
    global_index: tuple[int, ...]
    obs_dim: int
    occluded: tuple[str, ...] = ()

    @property
    def n_nodes(self) -> int:
        return len(self.nodes)

    @property
    def edge_dim(self) -> int:
        return self.edge_index.shape[1]

    def check_entities(self, names) -> tuple[str, ...]:
        """Return ``names`` as a tuple, or raise listing the valid entity names."""
        return _check(names, self.entities, f"entity of {self.robot}")

    def check_joints(self, names) -> tuple[str, ...]:
        """Return ``names`` as a tuple, or raise listing the valid (actuated) joint names."""
        return _check(names, self.action_names, f"joint of {self.robot}")

    def without(self, occluded) -> EntityGraph:
        """The graph after removing ``occluded`` entities' dims from the observation.

        Kept dims keep their relative order (index ``i`` becomes its rank among the kept dims);
        an occluded link's edge disappears (its nodes stay), an occluded goal empties the globals.
        """
        occluded = self.check_entities(occluded)
        if not occluded:
            return self
        dropped = {i for e in occluded for i in self.obs_indices[e]}
        kept = [i for i in range(self.obs_dim) if i not in dropped]
        new = {old: k for k, old in enumerate(kept)}
        edges = [k for k, e in enumerate(self.edge_entities) if e not in occluded]
        index = self.edge_index[edges]
        index = np.vectorize(lambda i: new.get(int(i), -1))(index) if index.size else index
        return replace(
            self,
            entities=tuple(e for e in self.entities if e not in occluded),
            obs_indices={
                e: tuple(new[i] for i in ix) for e, ix in self.obs_indices.items() if e not in occluded
            },
            senders=tuple(self.senders[k] for k in edges),
            receivers=tuple(self.receivers[k] for k in edges),
            edge_entities=tuple(self.edge_entities[k] for k in edges),
            edge_index=index.reshape(len(edges), self.edge_dim),
            global_index=tuple(new[i] for i in self.global_index if i in new),
            obs_dim=len(kept),
            occluded=self.occluded + occluded,
        )


def _check(names, valid, what) -> tuple[str, ...]:
    names = (names,) if isinstance(names, str) else tuple(names or ())
    unknown = [n for n in names if n not in valid]
    if unknown:
        raise ValueError(f"unknown {what}: {', '.join(map(repr, unknown))}; valid: {', '.join(valid)}")
    if len(set(names)) != len(names):
        raise ValueError(f"repeated {what} in {list(names)}")
    return names


def observation_layout(env: gym.Env):
    """``(qpos_adr → obs index | None, dof_adr → obs index | None, goal indices)`` of an env.

    Gymnasium's MuJoCo locomotion envs observe ``qpos[k:]`` then ``qvel`` (``k = 1`` when the
    current x position is excluded); the joint-torque FetchReach declares its own layout.
    """
    env = env.unwrapped
    if hasattr(env, "qpos_obs_index"):
        return env.qpos_obs_index, env.qvel_obs_index, env.goal_obs_indices()
    skip = 1 if env._exclude_current_positions_from_observation else 0
    nq = env.model.nq
    return (lambda a: a - skip if a >= skip else None), (lambda a: nq - skip + a), []


def resolve(robot: RobotSpec, env: gym.Env) -> EntityGraph:
    """Derive the :class:`EntityGraph` of ``robot`` from ``env``'s MuJoCo model."""
    model = env.unwrapped.model
    qpos_obs, qvel_obs, goal_index = observation_layout(env)
    body_id = {model.body(b).name: b for b in range(model.nbody)}
    nodes: list[str] = []
    senders, receivers, rows = [], [], []
    obs_indices: dict[str, tuple[int, ...]] = {}
    owner: dict[int, str] = {}  # joint id → entity
    for entity in robot.entities:
        if entity.body not in body_id:
            raise ValueError(f"{robot.name}: body {entity.body!r} is not in the model")
        child = body_id[entity.body]
        parent = int(model.body_parentid[child])
        joints = [j for j in range(model.njnt) if model.jnt_bodyid[j] == child]
        q = [qpos_obs(int(model.jnt_qposadr[j]) + d) for j in joints for d in range(_nq(model, j))]
        qd = [qvel_obs(int(model.jnt_dofadr[j]) + d) for j in joints for d in range(_nv(model, j))]
        features = [i for i in q + qd if i is not None]
        obs_indices[entity.name] = tuple(sorted(features))
        owner.update({j: entity.name for j in joints})
        for b in (model.body(parent).name, model.body(child).name):
            if b not in nodes:
                nodes.append(b)
        senders.append(nodes.index(model.body(child).name))
        receivers.append(nodes.index(model.body(parent).name))
        rows.append(features)
    if robot.goal:
        obs_indices[GOAL] = tuple(goal_index)
    width = max(len(r) for r in rows)
    edge_index = np.array([r + [-1] * (width - len(r)) for r in rows], dtype=np.int64)
    action_names = _action_names(robot, model, owner)
    graph = EntityGraph(
        robot=robot.name,
        entities=tuple(obs_indices),
        obs_indices=obs_indices,
        action_names=tuple(action_names),
        nodes=tuple(nodes),
        senders=tuple(senders),
        receivers=tuple(receivers),
        edge_entities=tuple(e.name for e in robot.entities),
        edge_index=edge_index,
        global_index=tuple(goal_index),
        obs_dim=int(env.observation_space.shape[0]),
    )
    covered = sorted(i for ix in obs_indices.values() for i in ix)
    if covered != list(range(graph.obs_dim)):
        raise ValueError(f"{robot.name}: entities do not partition the observation ({covered})")
    return graph


def _action_names(robot: RobotSpec, model, owner: dict[int, str]) -> list[str]:
    """The entity each actuator drives (through its joint), in actuator order."""
    names = []
    for a in range(model.nu):
        joint = int(model.actuator_trnid[a, 0])
        if joint not in owner:
            raise ValueError(
                f"{robot.name}: actuator {a} drives joint {model.joint(joint).name!r}, not an entity's"
            )
        names.append(owner[joint])
    return names


def _nq(model, j) -> int:
    return {0: 7, 1: 4}.get(int(model.jnt_type[j]), 1)  # free, ball, slide/hinge


def _nv(model, j) -> int:
    return {0: 6, 1: 3}.get(int(model.jnt_type[j]), 1)


def make_gym(
    name: str,
    include_rootx: bool = False,
    gravity_compensation: bool = False,
    max_episode_steps: int | None = None,
) -> gym.Env:
    """The gymnasium env of a robot with its options checked (one place for both robots).

    ``include_rootx`` (walker2d): observe the absolute forward position too, via gymnasium's
    ``exclude_current_positions_from_observation=False`` (the authors' 18-dim observation).
    ``gravity_compensation`` (fetch_reach): MuJoCo ``gravcomp`` on the arm.
    """
    robot = robot_spec(name)
    kwargs = {"max_episode_steps": max_episode_steps} if max_episode_steps else {}
    if include_rootx:
        if robot.name != "walker2d":
            raise ValueError("include_rootx applies to walker2d only")
        kwargs["exclude_current_positions_from_observation"] = False
    if robot.name == "fetch_reach":
        kwargs["gravity_compensation"] = gravity_compensation
    elif gravity_compensation:
        raise ValueError("gravity_compensation applies to fetch_reach only")
    return gym.make(robot.env_id, **kwargs)


@cache
def entity_graph(name: str, include_rootx: bool = False) -> EntityGraph:
    """The resolved entity graph of a robot (builds its env once to read the model)."""
    env = make_gym(name, include_rootx=include_rootx)
    try:
        return resolve(robot_spec(name), env)
    finally:
        env.close()

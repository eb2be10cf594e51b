"""Entities: a robot described in the paper's words, derived from its MuJoCo model.

An *entity* is a part of the robot the explanation talks about. Most entities are a *link*: a
body moved by one or more joints, relative to its parent. Its observation dims are the ``[q, q̇]``
of those joints (and whatever else the layout puts on the body, such as its contact forces);
an actuated joint owns that action element (a *joint* in the paper's action-space sense). The
goal of FetchReach is a *global* entity. Everything — the links, observation and action indices,
the tree — is read from the model and the robot's :class:`~lrprl.envs.robots.Layout`, never typed
in: the registry entry (:mod:`lrprl.envs.robots`) only names the layout and the naming rule.

Graph (Battaglia et al. GN input, as in the authors' code): one directed edge per link, its body
= sender, the nearest ancestor that is a link's body (else its parent body) = receiver; the nodes
are those bodies. Edge features are the link's observation dims, zero-padded to the widest edge;
node features are empty; global features are the goal (or empty). Nodes and edges are in the
model's body order (deterministic).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import cache

import gymnasium as gym
import numpy as np

from lrprl.envs.robots import Robot, make_gym, robot_spec

GOAL = "goal"
HINGE_OR_SLIDE = (2, 3)  # mjJNT_SLIDE, mjJNT_HINGE
JOINT_TRANSMISSION = 0  # mjTRN_JOINT


@dataclass(frozen=True)
class EntityGraph:
    """A robot's entities resolved against its MuJoCo model and observation layout.

    Attributes:
        entities: entity names, links in spec order, then ``goal`` if present.
        obs_indices: entity → indices into the flat observation.
        action_names: one per action element, the entity whose joint the actuator drives.
        nodes: body names; ``senders[k] → receivers[k]`` is edge k (child → parent).
        edge_entities: the entity of each edge.
        edge_bodies: the MuJoCo body id of each edge's link (its sender).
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
    edge_bodies: tuple[int, ...]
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
            edge_bodies=tuple(self.edge_bodies[k] for k in edges),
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


def resolve(robot: Robot, env: gym.Env) -> EntityGraph:
    """Derive the :class:`EntityGraph` of ``robot`` from ``env``'s MuJoCo model and layout."""
    model = env.unwrapped.model
    layout = robot.layout_of(env)
    links = [b for b in range(1, model.nbody) if model.body_jntnum[b] > 0]
    names = {b: entity_name(robot, model, b) for b in links}
    if len(set(names.values())) < len(names):
        raise ValueError(f"{robot.name}: two links share an entity name ({sorted(names.values())})")
    extras: dict[int, list[int]] = {b: [] for b in links}
    for body, ix in layout.bodies.items():
        if (link := _link_of(model, names, body)) is not None:
            extras[link].extend(ix)
    obs_indices: dict[str, tuple[int, ...]] = {}
    owner: dict[int, str] = {}  # joint id → entity
    rows = []  # each link's edge features: its joints' observed [q, q̇], then its bodies' extras
    for b in links:
        joints = _joints(model, b)
        q = [layout.qpos(int(model.jnt_qposadr[j]) + d) for j in joints for d in range(_nq(model, j))]
        qd = [layout.qvel(int(model.jnt_dofadr[j]) + d) for j in joints for d in range(_nv(model, j))]
        rows.append([i for i in q + qd if i is not None] + extras[b])
        obs_indices[names[b]] = tuple(sorted(rows[-1]))
        owner.update({j: names[b] for j in joints})
    nodes, senders, receivers = _body_edges(model, links, names)
    for name, ix in layout.globals.items():
        obs_indices[name] = tuple(ix)
    width = max(len(r) for r in rows)
    graph = EntityGraph(
        robot=robot.name,
        entities=tuple(obs_indices),
        obs_indices=obs_indices,
        action_names=tuple(_action_names(robot, model, owner)),
        nodes=nodes,
        senders=senders,
        receivers=receivers,
        edge_entities=tuple(names[b] for b in links),
        edge_bodies=tuple(links),
        edge_index=np.array([r + [-1] * (width - len(r)) for r in rows], dtype=np.int64),
        global_index=tuple(i for ix in layout.globals.values() for i in ix),
        obs_dim=int(env.observation_space.shape[0]),
    )
    covered = sorted(i for ix in obs_indices.values() for i in ix)
    if covered != list(range(graph.obs_dim)):
        raise ValueError(f"{robot.name}: entities do not partition the observation ({covered})")
    return graph


def _link_of(model, names: dict[int, str], body: int) -> int | None:
    """The link a body moves with: itself or its nearest ancestor that a joint moves."""
    while body > 0 and body not in names:
        body = int(model.body_parentid[body])
    return body if body > 0 else None


def _body_edges(model, links: list[int], names: dict[int, str]):
    """``(nodes, senders, receivers)``: an edge per link, from it to its nearest ancestor link
    (else its parent body), nodes named and numbered in the order the edges first meet them."""
    nodes: list[str] = []
    senders, receivers = [], []
    for b in links:
        parent = int(model.body_parentid[b])
        receiver = _link_of(model, names, parent) or parent
        for node in (receiver, b):
            if node_name(model, node, names) not in nodes:
                nodes.append(node_name(model, node, names))
        senders.append(nodes.index(node_name(model, b, names)))
        receivers.append(nodes.index(node_name(model, receiver, names)))
    return tuple(nodes), tuple(senders), tuple(receivers)


def entity_name(robot: Robot, model, body: int) -> str:
    """A link's entity name: its body's name, or (``naming="joint"``, or an unnamed body) the
    name of the one hinge/slide that moves it; the registry's prefix and suffix stripped."""
    joints = _joints(model, body)
    name = model.body(body).name
    by_joint = len(joints) == 1 and int(model.jnt_type[joints[0]]) in HINGE_OR_SLIDE
    if (robot.naming == "joint" and by_joint) or not name:
        name = model.joint(joints[0]).name or f"body{body}"
    prefix, suffix = robot.strip
    return name.removeprefix(prefix).removesuffix(suffix)


def node_name(model, body: int, entity_names: dict[int, str]) -> str:
    """A node's name: its body's name, else its link's entity name."""
    return model.body(body).name or entity_names.get(body, f"body{body}")


def _joints(model, body: int) -> list[int]:
    start = int(model.body_jntadr[body])
    return list(range(start, start + int(model.body_jntnum[body])))


def _action_names(robot: Robot, model, owner: dict[int, str]) -> list[str]:
    """The entity each actuator drives (through its joint), in actuator order."""
    names = []
    for a in range(model.nu):
        joint = int(model.actuator_trnid[a, 0])
        if int(model.actuator_trntype[a]) != JOINT_TRANSMISSION:
            raise ValueError(f"{robot.name}: actuator {a} drives a tendon or site, not a joint")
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


@cache
def entity_graph(name: str, include_rootx: bool = False) -> EntityGraph:
    """The resolved entity graph of a robot (builds its env once to read the model)."""
    env = make_gym(name, include_rootx=include_rootx)
    try:
        return resolve(robot_spec(name), env)
    finally:
        env.close()

"""TorchRL transforms that turn a robot's flat observation into the paper's inputs and ablations.

* :class:`ToGraph` — flat observation → GN input graph ``G(V, E, u)`` (paper eq. 4).
* :class:`OccludeEntities` — the paper's occlusion: an entity's dims are *removed*, not zeroed.
* :class:`ZeroTorque` — blocking as the paper's text puts it: no torque on the joint (``a_j := 0``).
* :func:`lock_joints` — blocking as the authors' code did it: the joint's range is locked in the
  MuJoCo model (a broken joint; its actuator still pushes against the limit).
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.data import Composite, Unbounded
from torchrl.envs.transforms import Transform

from lrprl.envs.entities import EntityGraph

GRAPH = "graph"
EDGES, NODES, GLOBALS = (GRAPH, "edges"), (GRAPH, "nodes"), (GRAPH, "globals")


class ToGraph(Transform):
    """Flat observation ``x`` → ``("graph", "edges")`` ``[*B, E, F]``, ``("graph", "nodes")``
    ``[*B, N, 0]``, ``("graph", "globals")`` ``[*B, G]``.

    ``edges[..., k, f] = x[..., edge_index[k, f]]`` (0 where ``edge_index = -1``: padding),
    ``globals = x[..., global_index]``. The topology (``senders``, ``receivers``, ``n_nodes``) is
    static, so it lives on the transform and in the :class:`EntityGraph` the networks are built
    from, not in every stored transition. The flat observation is kept (MLP nets read it).
    """

    def __init__(self, graph: EntityGraph, in_key="observation"):
        super().__init__(in_keys=[in_key], out_keys=[EDGES, NODES, GLOBALS])
        self.graph = graph
        index = torch.as_tensor(graph.edge_index, dtype=torch.long)
        self.register_buffer("edge_index", torch.where(index < 0, graph.obs_dim, index))
        self.register_buffer("global_index", torch.as_tensor(graph.global_index, dtype=torch.long))
        self.register_buffer("senders", torch.as_tensor(graph.senders, dtype=torch.long))
        self.register_buffer("receivers", torch.as_tensor(graph.receivers, dtype=torch.long))

    def graph_of(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        padded = torch.cat([obs, obs.new_zeros(*obs.shape[:-1], 1)], -1)
        edges = padded[..., self.edge_index]
        nodes = obs.new_zeros(*obs.shape[:-1], self.graph.n_nodes, 0)
        return edges, nodes, obs[..., self.global_index]

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        obs = next_tensordict.get(self.in_keys[0])
        for key, value in zip(self.out_keys, self.graph_of(obs)):
            next_tensordict.set(key, value)
        return next_tensordict

    forward = _call

    def _reset(self, tensordict, tensordict_reset):
        return self._call(tensordict_reset)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        g, obs = self.graph, observation_spec[self.in_keys[0]]
        batch = observation_spec.shape
        kw = dict(dtype=obs.dtype, device=obs.device)
        observation_spec[GRAPH] = Composite(
            edges=Unbounded(shape=(*batch, len(g.senders), g.edge_dim), **kw),
            nodes=Unbounded(shape=(*batch, g.n_nodes, 0), **kw),
            globals=Unbounded(shape=(*batch, len(g.global_index)), **kw),
            shape=batch,
        )
        return observation_spec


class OccludeEntities(Transform):
    """Remove the entities' observation dims: ``x' = x[..., kept]`` with ``kept`` in ascending order.

    ``graph.without(entities)`` describes the occluded observation (put :class:`ToGraph` of it after
    this transform for a graph observation).
    """

    def __init__(self, graph: EntityGraph, entities: Sequence[str], in_key="observation"):
        super().__init__(in_keys=[in_key], out_keys=[in_key])
        self.entities = graph.check_entities(entities)
        self.register_buffer("kept", torch.as_tensor(self.kept_dims(graph, entities), dtype=torch.long))

    @staticmethod
    def kept_dims(graph: EntityGraph, entities: Sequence[str]) -> list[int]:
        dropped = {i for e in graph.check_entities(entities) for i in graph.obs_indices[e]}
        return [i for i in range(graph.obs_dim) if i not in dropped]

    @classmethod
    def per_row(cls, graph: EntityGraph, rows: Sequence[Sequence[str]]) -> OccludeEntities:
        """Row ``k`` of a batched env ``[K]`` loses entities ``rows[k]`` (as many dims each):
        ``x'[k] = x[k, kept[k]]``. The members of a pack of settings occlude different entities."""
        out = cls(graph, rows[0])
        out.entities = [graph.check_entities(r) for r in rows]
        out.kept = torch.as_tensor([cls.kept_dims(graph, r) for r in rows], dtype=torch.long)
        return out

    def _apply_transform(self, obs: torch.Tensor) -> torch.Tensor:
        if self.kept.ndim == 2:  # per row of a batched env: obs [K, d]
            return obs.gather(-1, self.kept)
        return obs[..., self.kept]

    def _reset(self, tensordict, tensordict_reset):
        return self._call(tensordict_reset)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        key = self.in_keys[0]
        spec = observation_spec[key]
        observation_spec[key] = Unbounded(
            shape=(*spec.shape[:-1], self.kept.shape[-1]), dtype=spec.dtype, device=spec.device
        )
        return observation_spec


class ZeroTorque(Transform):
    """Blocking by zero torque: ``a_j := 0`` for the blocked action elements before the env steps.

    The policy still outputs the full action (its spec is unchanged); the stored action is the
    policy's, the simulator receives the zeroed one.
    """

    def __init__(self, action_indices: Sequence[int], in_key="action"):
        super().__init__(in_keys_inv=[in_key], out_keys_inv=[in_key])
        self.register_buffer("blocked", torch.as_tensor(list(action_indices), dtype=torch.long))

    @classmethod
    def per_row(cls, rows: Sequence[Sequence[int]], n_actions: int) -> ZeroTorque:
        """Row ``k`` of a batched env ``[K]`` has action elements ``rows[k]`` blocked."""
        out = cls([])
        out.blocked = torch.zeros(len(rows), n_actions, dtype=torch.bool)
        for k, row in enumerate(rows):
            out.blocked[k, list(row)] = True
        return out

    def _inv_apply_transform(self, action: torch.Tensor) -> torch.Tensor:
        if self.blocked.dtype == torch.bool:  # a mask per row
            return action.masked_fill(self.blocked, 0)
        action = action.clone()
        action[..., self.blocked] = 0
        return action


LOCK_HALF_WIDTH = 1e-4  # the authors' locked range: q0 ± 1e-4


def lock_joints(
    model: mujoco.MjModel,
    joint_ids: Sequence[int],
    centers: Sequence[float] | None = None,
    half_width: float = LOCK_HALF_WIDTH,
    armature: float = 0.0,
):
    """Blocking by locking: limit each joint to ``[c - w, c + w]`` in the MuJoCo model (in place).

    ``c`` is the joint's angle in ``centers`` (the env's reset pose: the joint breaks where it
    stands), else its reference position ``qpos0`` (0 for a hinge: the authors' lock). The
    actuator is kept, so the policy still spends torque on a joint that cannot move — the paper's
    "broken joint". MuJoCo limits are soft; the limit's ``solref``/``solimp`` are made stiff so the
    joint holds under full torque; ``armature`` is added to the joint's rotor inertia where the
    model's timestep leaves even that limit too soft (the robot's ``lock_armature``).
    """
    for k, j in enumerate(joint_ids):
        c = model.qpos0[model.jnt_qposadr[j]] if centers is None else centers[k]
        model.jnt_limited[j] = 1
        model.jnt_range[j] = np.array([c - half_width, c + half_width])
        # a stiff limit (the fastest stable time constant, 2 timesteps) so a locked joint holds
        model.jnt_solref[j] = np.array([2 * model.opt.timestep, 1.0])
        model.jnt_solimp[j, :3] = np.array([0.99, 0.999, 0.001])
        if armature:
            model.dof_armature[model.jnt_dofadr[j]] += armature
    return model

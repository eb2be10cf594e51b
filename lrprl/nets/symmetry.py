"""The symmetries of a robot's body graph, and what they mean for a GN.

An *automorphism* of the entity graph (:class:`~lrprl.envs.entities.EntityGraph`) is a pair of
permutations — nodes ``π`` and edges ``σ`` — with ``(s_σ(k), r_σ(k)) = (π(s_k), π(r_k))`` for
every edge k, which maps each edge onto one of the same feature layout (its real features and
padding) and the same number of actuators. Walker2d has one besides the identity (the legs
swapped), HalfCheetah one (back and front legs: the graph cannot tell them apart), Ant 24 (its
four legs in any order), a chain such as FetchReachJoint's arm none. The body graph is a forest
(one edge per link, child → parent), so its automorphisms are found by matching subtrees of equal
shape (:func:`automorphisms`), not by trying every permutation.

What a GN does under them (tested for every registry robot, ``tests/test_symmetry.py``):

* the paper's GN — every φ shared by all edges (nodes), every ρ a mean, empty node features, the
  actions read from the pooled globals — is **invariant**: ``μ(σs) = μ(s)``, with either block
  and at any depth. A mirror-symmetric robot's natural symmetry is equivariance,
  ``μ(σs) = σμ(s)``: an invariant policy moves both legs alike in mirrored states, and its
  critic ``Q(σs, a) = Q(s, a)`` has the wrong symmetry too (right: ``Q(σs, σa) = Q(s, a)``).
  LRP inherits the invariance, ``R(σs)[a, σe] = R(s)[a, e]``: over mirror-symmetric states the
  relevance of an action to its own leg and to the other leg are averaged alike, so no heatmap of
  this GN can be diagonal between a robot's interchangeable limbs;
* a per-joint readout (``readout="joint"``) is **equivariant**: action i is read at the edge its
  joint moves, by a head shared across joints, so permuting the joints permutes the actions;
* an identity one-hot per edge (``identity=True``) breaks every symmetry, as an MLP has none.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import torch

from lrprl.envs.entities import EntityGraph

MAX_AUTOMORPHISMS = 10_000


@dataclass(frozen=True)
class Automorphism:
    """``nodes[i]``: where node i goes; ``edges[k]``: where edge k goes; ``actions[i]``: where
    action i goes (the action of edge k's j-th actuator to edge σ(k)'s j-th)."""

    nodes: tuple[int, ...]
    edges: tuple[int, ...]
    actions: tuple[int, ...]

    @property
    def is_identity(self) -> bool:
        return self.edges == tuple(range(len(self.edges)))

    def edge_features(self, edges: torch.Tensor) -> torch.Tensor:
        """``σ`` applied to edge features ``[*B, E, F]``: edge k's features move to edge σ(k)."""
        return edges[..., _inverse(self.edges), :]

    def actions_of(self, actions: torch.Tensor) -> torch.Tensor:
        """``σ`` applied to an action vector ``[*B, A]``."""
        return actions[..., _inverse(self.actions)]

    def observation(self, obs: torch.Tensor, graph: EntityGraph) -> torch.Tensor:
        """``σ`` applied to a flat observation ``[*B, D]``: each edge's observation dims take the
        values of the edge that maps onto it (the globals, e.g. a goal, stay)."""
        index = list(range(obs.shape[-1]))
        for k, target in enumerate(self.edges):
            for src, dst in zip(graph.edge_index[k], graph.edge_index[target]):
                if src >= 0:
                    index[int(dst)] = int(src)
        return obs[..., index]

    def entity_names(self, graph: EntityGraph) -> dict[str, str]:
        """``{entity: the entity it maps to}`` for the links that move."""
        names = graph.edge_entities
        return {names[k]: names[t] for k, t in enumerate(self.edges) if k != t}


def _inverse(perm) -> list[int]:
    inverse = [0] * len(perm)
    for i, p in enumerate(perm):
        inverse[p] = i
    return inverse


def automorphisms(graph: EntityGraph) -> list[Automorphism]:
    """Every automorphism of the body graph (module docstring), the identity first."""
    n = graph.n_nodes
    up = {s: k for k, s in enumerate(graph.senders)}  # node → its edge to the parent
    if len(up) != len(graph.senders):
        raise ValueError(f"{graph.robot}: a body with two parent edges; the body graph must be a forest")
    children: dict[int | None, list[int]] = {}
    for v in range(n):
        parent = graph.receivers[up[v]] if v in up else None
        children.setdefault(parent, []).append(v)
    actuators = [graph.action_names.count(e) for e in graph.edge_entities]
    layout = [tuple(bool(i >= 0) for i in row) for row in graph.edge_index]

    shape: dict[int, tuple] = {}

    def shape_of(v: int) -> tuple:
        if v not in shape:
            edge = up.get(v)
            own = () if edge is None else (layout[edge], actuators[edge])
            shape[v] = (own, tuple(sorted(shape_of(c) for c in children.get(v, []))))
        return shape[v]

    def matchings(a: list[int], b: list[int]):
        """Every bijection a → b between nodes of equal shape, with their subtrees' maps."""
        if not a:
            yield {}
            return
        first, rest = a[0], a[1:]
        for i, candidate in enumerate(b):
            if shape_of(candidate) != shape_of(first):
                continue
            for inner in isomorphisms(first, candidate):
                for outer in matchings(rest, b[:i] + b[i + 1 :]):
                    yield inner | outer

    def isomorphisms(a: int, b: int):
        for below in matchings(children.get(a, []), children.get(b, [])):
            yield {a: b} | below

    found = []
    for mapping in itertools.islice(matchings(children[None], children[None]), MAX_AUTOMORPHISMS):
        nodes = tuple(mapping[v] for v in range(n))
        edges = tuple(up[nodes[s]] for s in graph.senders)
        found.append(Automorphism(nodes, edges, _action_map(graph, edges)))
    return sorted(found, key=lambda a: not a.is_identity)


def _action_map(graph: EntityGraph, edges: tuple[int, ...]) -> tuple[int, ...]:
    """Action i (the j-th actuator of edge k) → the j-th actuator of edge σ(k)."""
    of_edge = [graph.edge_entities.index(name) for name in graph.action_names]
    slots = [of_edge[:i].count(k) for i, k in enumerate(of_edge)]
    where = {(k, j): i for i, (k, j) in enumerate(zip(of_edge, slots))}
    return tuple(where[(edges[k], j)] for k, j in zip(of_edge, slots))

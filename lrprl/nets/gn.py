"""The graph-network (GN) block of Battaglia et al. (2018) with the paper's simplifications (§3).

For a graph with edge features ``e_k`` (sender ``s_k``, receiver ``r_k``), node features ``v_i``
and global features ``u``, one block computes::

    e'_k = φe(e_k)                                       (the edge's own features only)
    v'_i = φv([v_i, ρ_in(E')_i, ρ_out(E')_i])            ρ_in: mean of edges with r_k = i,
                                                         ρ_out: mean of edges with s_k = i
    u'   = φu([u, ρ_v→u(V'), ρ_e→u(E')])                 means over all nodes / all edges

with each φ a linear map followed by a ReLU (none on an output head). Every aggregation ρ is a
:class:`MeanAggregation` module — an explicit, fixed linear map ``y = A x`` over the entity axis —
so LRP can give it its own rule (docs/explanation.md: through a functional ``torch.mean``,
gradient-based LRP gives every entity the same relevance).
No module is called twice in a forward pass: each φ is applied once to a batched tensor.
Shapes: edges ``[*B, E, Fe]``, nodes ``[*B, N, Fv]``, globals ``[*B, Fu]``.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn


class MeanAggregation(nn.Module):
    """``y[..., i, :] = Σ_k A[i, k] x[..., k, :]`` with ``A`` a fixed row-normalised 0/1 matrix.

    ``A[i, k] = 1/n_i`` for the ``n_i = |{k : segment_k = i}|`` items of segment i (rows of empty
    segments are 0, giving a zero mean), or ``1/K`` everywhere for a global mean
    (``segments=None``). Each item belongs to exactly one segment, so ``A`` is also kept as
    ``segment[k]`` and ``share[k] = A[segment[k], k]``. ``A`` is rebuilt from the integer counts
    whenever the module changes dtype or device, so it is exact in every precision (``1/7`` in
    float64 is not a float32 ``1/7`` cast up).
    """

    def __init__(self, n_items: int, n_segments: int = 1, segments: Sequence[int] | None = None):
        super().__init__()
        segment = torch.zeros(n_items, dtype=torch.long) if segments is None else torch.as_tensor(segments)
        self.n_segments = n_segments
        self.register_buffer("segment", segment.long())
        self.register_buffer("weight", torch.empty(0))
        self.register_buffer("share", torch.empty(0))
        self._derive()

    @property
    def count(self) -> torch.Tensor:
        """``n_i``, the number of items of each segment (0 for an empty one)."""
        return torch.bincount(self.segment, minlength=self.n_segments)

    def _derive(self) -> None:
        """``A`` and ``share`` from the integer segment counts, in the buffers' current dtype."""
        items = torch.arange(len(self.segment), device=self.segment.device)
        self.share = 1.0 / self.count.to(self.weight.dtype)[self.segment]
        self.weight = torch.zeros(self.n_segments, len(items), dtype=self.weight.dtype, device=items.device)
        self.weight[self.segment, items] = self.share

    def _apply(self, fn, *args, **kwargs):
        out = super()._apply(fn, *args, **kwargs)
        self._derive()
        return out

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        weight = self.weight.to(x.dtype)
        if x.dim() < 3:
            return torch.matmul(weight, x)
        # A batch [*B, K, F] as one [n_segments × K]·[K × (B·F)] product, not one per sample
        # (each output is the same sum of the same products)
        items = x.movedim(-2, 0)
        y = torch.matmul(weight, items.reshape(items.shape[0], -1))
        return y.view(self.weight.shape[0], *items.shape[1:]).movedim(0, -2)


class GNBlock(nn.Module):
    """One GN block (module docstring). ``global_out=None`` leaves φu out (the last block: the
    readout reads ``[u, ρv→u(V'), ρe→u(E')]`` instead). ``full=True``: φe and φv also read the
    end nodes and the globals (Battaglia et al.'s block)."""

    def __init__(
        self,
        senders: Sequence[int],
        receivers: Sequence[int],
        n_nodes: int,
        edge_in: int,
        node_in: int,
        global_in: int,
        edge_out: int,
        node_out: int,
        global_out: int | None,
        activate_globals: bool = True,
        full: bool = False,
    ):
        super().__init__()
        n_edges = len(senders)
        self.full = full
        if full:  # (buffers only where used: the paper's block keeps the state of lrprl 0.2's checkpoints)
            self.register_buffer("senders", torch.as_tensor(senders, dtype=torch.long), persistent=False)
            self.register_buffer("receivers", torch.as_tensor(receivers, dtype=torch.long), persistent=False)
        context = 2 * node_in + global_in if full else 0
        self.phi_e = nn.Linear(edge_in + context, edge_out)
        self.relu_e = nn.ReLU()
        self.rho_in = MeanAggregation(n_edges, n_nodes, receivers)
        self.rho_out = MeanAggregation(n_edges, n_nodes, senders)
        self.phi_v = nn.Linear(node_in + 2 * edge_out + (global_in if full else 0), node_out)
        self.relu_v = nn.ReLU()
        self.rho_v_u = MeanAggregation(n_nodes)
        self.rho_e_u = MeanAggregation(n_edges)
        self.global_in = global_in
        self.phi_u = None if global_out is None else nn.Linear(global_in + node_out + edge_out, global_out)
        self.relu_u = nn.ReLU() if activate_globals and global_out is not None else nn.Identity()

    def aggregate_globals(self, edges, nodes, globals_):
        """``[u, ρv→u(V'), ρe→u(E')]``, the input of φu; ``[*B, Fu + Hv + He]``."""
        v_bar = self.rho_v_u(nodes).squeeze(-2)
        e_bar = self.rho_e_u(edges).squeeze(-2)
        return torch.cat([globals_, v_bar, e_bar], -1)

    def forward(self, edges, nodes, globals_):
        if self.full:  # φe([e_k, v_s_k, v_r_k, u])
            edges = torch.cat(
                [edges, *end_nodes(nodes, self.senders, self.receivers), broadcast(globals_, edges)], -1
            )
        edges = self.relu_e(self.phi_e(edges))
        node_in = [nodes, self.rho_in(edges), self.rho_out(edges)]
        if self.full:  # φv([v_i, ρin, ρout, u])
            node_in.append(broadcast(globals_, nodes))
        nodes = self.relu_v(self.phi_v(torch.cat(node_in, -1)))
        if self.phi_u is None:
            return edges, nodes, self.aggregate_globals(edges, nodes, globals_)
        globals_ = self.relu_u(self.phi_u(self.aggregate_globals(edges, nodes, globals_)))
        return edges, nodes, globals_


def end_nodes(nodes: torch.Tensor, senders: torch.Tensor, receivers: torch.Tensor):
    """``(v_s_k, v_r_k)`` for every edge k, ``[*B, E, Fv]`` each (a gather: relevance scatters back)."""
    return nodes.index_select(-2, senders), nodes.index_select(-2, receivers)


def broadcast(globals_: torch.Tensor, items: torch.Tensor) -> torch.Tensor:
    """``u`` ``[*B, Fu]`` copied to every item of ``items`` ``[*B, K, ·]``: ``[*B, K, Fu]``."""
    return globals_.unsqueeze(-2).expand(*items.shape[:-1], globals_.shape[-1])


BLOCKS = ("simplified", "full")
READOUTS = ("global", "joint")


class GraphNetwork(nn.Module):
    """GN blocks of the given widths (the paper: two, 256 then 128); every block but the last has
    φu, the last hands ``[u', ρv→u(V''), ρe→u(E'')]`` to the readout heads (no activation).

    ``block``: ``"simplified"`` (the paper's: φe(e_k), φv([v_i, ρin, ρout])) or ``"full"``
    (Battaglia et al.: φe([e_k, v_s, v_r, u]), φv([v_i, ρin, ρout, u])).

    ``readout``: ``"global"`` (the paper's) — each head reads the pooled globals, so its outputs
    are invariant under every automorphism of the body graph (``lrprl.nets.symmetry``); or
    ``"joint"`` — one head shared by all joints reads, for output i, the features of the edge
    ``output_edges[i]`` drives, its two end nodes and the pooled globals
    ``[e''_k, v''_s, v''_r, ū]`` (NerveNet, Shared Modular Policies), so a permutation of joints
    that maps the graph onto itself permutes the outputs alike (equivariance). ``output_slots[i]``
    picks output i's element of the head when several outputs share an edge.

    ``identity=True`` appends a one-hot of the edge's index to every edge's input features (each
    entity knows which it is: no symmetry left); its relevance is a constant's, absorbed like a
    bias's. ``heads`` names the output maps and their sizes (policy: ``loc``, ``log_std``; critic:
    a global ``embedding``; a joint readout's heads are per output, so their size is the number
    of outputs).
    """

    def __init__(
        self,
        senders: Sequence[int],
        receivers: Sequence[int],
        n_nodes: int,
        edge_dim: int,
        node_dim: int,
        global_dim: int,
        heads: dict[str, int],
        hidden: Sequence[int] = (256, 128),
        block: str = "simplified",
        readout: str = "global",
        identity: bool = False,
        output_edges: Sequence[int] | None = None,
        output_slots: Sequence[int] | None = None,
    ):
        super().__init__()
        if block not in BLOCKS or readout not in READOUTS:
            raise ValueError(
                f"unknown GN block {block!r} or readout {readout!r}; valid: {BLOCKS}, {READOUTS}"
            )
        if not hidden:
            raise ValueError("a GraphNetwork needs at least one block width")
        n_edges, full = len(senders), block == "full"
        self.readout, self.n_blocks = readout, len(hidden)
        if identity:
            self.register_buffer("identity", torch.eye(n_edges), persistent=False)
        else:
            self.identity = None
        edge_in, node_in, global_in = edge_dim + (n_edges if identity else 0), node_dim, global_dim
        for i, width in enumerate(hidden):
            last = i == len(hidden) - 1
            gn_block = GNBlock(
                senders, receivers, n_nodes, edge_in, node_in, global_in,
                width, width, None if last else width, full=full,
            )  # fmt: skip
            self.add_module(f"block{i + 1}", gn_block)
            edge_in = node_in = width
            global_in = global_in + 2 * width if last else width
        if readout == "joint":
            self._joint_heads(senders, receivers, heads, edge_in, global_in, output_edges, output_slots)
        else:
            self.heads = nn.ModuleDict({name: nn.Linear(global_in, size) for name, size in heads.items()})

    def _joint_heads(self, senders, receivers, heads, edge_in, global_in, output_edges, output_slots):
        """The per-joint readout's heads: output i read from its edge's row, its end nodes and
        the globals (a head of ``per_edge`` outputs shared by the edges)."""
        if output_edges is None:
            raise ValueError("a joint readout needs output_edges (the edge each output is read from)")
        slots = [0] * len(output_edges) if output_slots is None else list(output_slots)
        per_edge = max(slots) + 1
        edges = torch.as_tensor(output_edges, dtype=torch.long)
        self.register_buffer("output_edges", edges, persistent=False)
        self.register_buffer("output_senders", torch.as_tensor(senders)[edges], persistent=False)
        self.register_buffer("output_receivers", torch.as_tensor(receivers)[edges], persistent=False)
        # output i: element slots[i] of the head at its edge's row, in a [*B, O·per_edge] flattening
        flat = [k * per_edge + s for k, s in enumerate(slots)]
        self.register_buffer("output_index", torch.as_tensor(flat, dtype=torch.long), persistent=False)
        self.heads = nn.ModuleDict({name: nn.Linear(3 * edge_in + global_in, per_edge) for name in heads})

    @property
    def blocks(self) -> list[GNBlock]:
        return [getattr(self, f"block{i + 1}") for i in range(self.n_blocks)]

    def forward(self, edges, nodes, globals_) -> tuple[torch.Tensor, ...]:
        if self.identity is not None:
            edges = torch.cat([edges, self.identity.to(edges.dtype).expand(*edges.shape[:-1], -1)], -1)
        for gn_block in self.blocks:
            edges, nodes, globals_ = gn_block(edges, nodes, globals_)
        if self.readout == "global":
            return tuple(head(globals_) for head in self.heads.values())
        per_output = self._joint_inputs(edges, nodes, globals_)
        return tuple(head(per_output).flatten(-2)[..., self.output_index] for head in self.heads.values())

    def _joint_inputs(self, edges, nodes, pooled) -> torch.Tensor:
        """``[e''_k, v''_s_k, v''_r_k, ū]`` for each output's edge k: ``[*B, O, 3H + Fū]``."""
        sender, receiver = end_nodes(nodes, self.output_senders, self.output_receivers)
        own = edges.index_select(-2, self.output_edges)
        return torch.cat([own, sender, receiver, broadcast(pooled, own)], -1)

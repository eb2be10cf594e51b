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
    """One GN block (module docstring). ``global_out=None`` leaves φu out (the policy's heads)."""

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
    ):
        super().__init__()
        n_edges = len(senders)
        self.phi_e = nn.Linear(edge_in, edge_out)
        self.relu_e = nn.ReLU()
        self.rho_in = MeanAggregation(n_edges, n_nodes, receivers)
        self.rho_out = MeanAggregation(n_edges, n_nodes, senders)
        self.phi_v = nn.Linear(node_in + 2 * edge_out, node_out)
        self.relu_v = nn.ReLU()
        self.rho_v_u = MeanAggregation(n_nodes)
        self.rho_e_u = MeanAggregation(n_edges)
        self.global_in = global_in
        self.phi_u = None if global_out is None else nn.Linear(global_in + node_out + edge_out, global_out)
        self.relu_u = nn.ReLU() if activate_globals and global_out is not None else nn.Identity()

    def aggregate_globals(self, edges, nodes, globals_):
        """``[u, ρ_v→u(V'), ρ_e→u(E')]``, the input of φu; ``[*B, Fu + Hv + He]``."""
        v_bar = self.rho_v_u(nodes).squeeze(-2)
        e_bar = self.rho_e_u(edges).squeeze(-2)
        return torch.cat([globals_, v_bar, e_bar], -1)

    def forward(self, edges, nodes, globals_):
        edges = self.relu_e(self.phi_e(edges))
        nodes = self.relu_v(self.phi_v(torch.cat([nodes, self.rho_in(edges), self.rho_out(edges)], -1)))
        if self.phi_u is None:
            return edges, nodes, self.aggregate_globals(edges, nodes, globals_)
        globals_ = self.relu_u(self.phi_u(self.aggregate_globals(edges, nodes, globals_)))
        return edges, nodes, globals_


class GraphNetwork(nn.Module):
    """Two GN blocks (hidden sizes 256 then 128) whose output is the last block's global features.

    ``heads`` names the output φu maps of the second block: one per head, all reading the same
    ``[u', ρ(V''), ρ(E'')]`` (the policy's mean and log-std heads; the critic's 64-d global).
    Heads have no activation.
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
    ):
        super().__init__()
        h1, h2 = hidden
        self.block1 = GNBlock(senders, receivers, n_nodes, edge_dim, node_dim, global_dim, h1, h1, h1)
        self.block2 = GNBlock(senders, receivers, n_nodes, h1, h1, h1, h2, h2, None)
        self.heads = nn.ModuleDict({name: nn.Linear(h1 + 2 * h2, size) for name, size in heads.items()})

    def forward(self, edges, nodes, globals_) -> tuple[torch.Tensor, ...]:
        _, _, phi_u_input = self.block2(*self.block1(edges, nodes, globals_))
        return tuple(head(phi_u_input) for head in self.heads.values())

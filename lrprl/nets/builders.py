"""Actor and critic ``TensorDictModule``s for SAC, graph (``gn``) or flat (``mlp``).

Policy (paper §3): ``(μ, log σ) = f(s)``, ``log σ`` clamped to [-20, 2], ``a = tanh(μ + σ ξ)``,
deterministic action ``tanh(μ)``. Q (twin: two built per run): GN → 64-d global (no activation)
→ ``[·, a]`` → 256-256 ReLU → 1; the MLP baselines are 256-256 ReLU throughout.
"""

from __future__ import annotations

import torch
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.modules import MLP, ProbabilisticActor, TanhNormal

from lrprl.envs.entities import EntityGraph
from lrprl.envs.transforms import EDGES, GLOBALS, NODES
from lrprl.nets.gn import GraphNetwork

LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0
GRAPH_KEYS = [EDGES, NODES, GLOBALS]


class GaussianHead(nn.Module):
    """``(μ, log σ) → (μ, σ = exp(clamp(log σ, -20, 2)))``."""

    def forward(self, loc, log_std):
        return loc, log_std.clamp(LOG_STD_MIN, LOG_STD_MAX).exp()


class GNPolicy(nn.Module):
    """Graph → (μ, σ): a :class:`GraphNetwork` with a ``loc`` and a ``log_std`` φu head."""

    def __init__(self, graph: EntityGraph, n_actions: int, hidden=(256, 128)):
        super().__init__()
        self.gn = gn_of(graph, {"loc": n_actions, "log_std": n_actions}, hidden)
        self.gaussian = GaussianHead()

    def forward(self, edges, nodes, globals_):
        return self.gaussian(*self.gn(edges, nodes, globals_))


class GNQValue(nn.Module):
    """``Q(s, a) = MLP([GN(s), a])``. The stacked SAC loss calls ``gn`` and ``mlp`` apart, as
    :meth:`forward` composes them, to reuse ``GN(s)`` across actions (``StackedSACLoss.twin_q``)."""

    def __init__(self, graph: EntityGraph, n_actions: int, hidden=(256, 128), embed=64, mlp=(256, 256)):
        super().__init__()
        self.gn = gn_of(graph, {"embedding": embed}, hidden)
        self.mlp = MLP(
            in_features=embed + n_actions, out_features=1, num_cells=list(mlp), activation_class=nn.ReLU
        )

    def forward(self, edges, nodes, globals_, action):
        (embedding,) = self.gn(edges, nodes, globals_)
        return self.mlp(torch.cat([embedding, action], -1))


class MLPPolicy(nn.Module):
    """Flat observation → (μ, σ) with a 256-256 ReLU MLP."""

    def __init__(self, obs_dim: int, n_actions: int, mlp=(256, 256)):
        super().__init__()
        self.mlp = MLP(
            in_features=obs_dim, out_features=2 * n_actions, num_cells=list(mlp), activation_class=nn.ReLU
        )
        self.gaussian = GaussianHead()

    def forward(self, observation):
        return self.gaussian(*self.mlp(observation).chunk(2, -1))


class MLPQValue(nn.Module):
    def __init__(self, obs_dim: int, n_actions: int, mlp=(256, 256)):
        super().__init__()
        self.mlp = MLP(
            in_features=obs_dim + n_actions, out_features=1, num_cells=list(mlp), activation_class=nn.ReLU
        )

    def forward(self, observation, action):
        return self.mlp(torch.cat([observation, action], -1))


def gn_of(graph: EntityGraph, heads: dict[str, int], hidden) -> GraphNetwork:
    return GraphNetwork(
        graph.senders,
        graph.receivers,
        graph.n_nodes,
        edge_dim=graph.edge_dim,
        node_dim=0,
        global_dim=len(graph.global_index),
        heads=heads,
        hidden=hidden,
    )


def obs_keys(net: str) -> list:
    if net not in ("gn", "mlp"):
        raise ValueError(f"unknown net {net!r}; valid: gn, mlp")
    return GRAPH_KEYS if net == "gn" else ["observation"]


def build_actor(net: str, graph: EntityGraph, action_spec, hidden=(256, 128), mlp=(256, 256)):
    """A TorchRL ``ProbabilisticActor`` (TanhNormal) around a GN or MLP policy.

    ``net="gn"`` reads the ``"graph"`` keys, ``net="mlp"`` reads ``"observation"``.
    """
    keys, n_actions = obs_keys(net), action_spec.shape[-1]
    policy = GNPolicy(graph, n_actions, hidden) if net == "gn" else MLPPolicy(graph.obs_dim, n_actions, mlp)
    return ProbabilisticActor(
        TensorDictModule(policy, in_keys=keys, out_keys=["loc", "scale"]),
        in_keys=["loc", "scale"],
        spec=action_spec,
        distribution_class=TanhNormal,
        distribution_kwargs={"low": action_spec.space.low, "high": action_spec.space.high},
        return_log_prob=False,
    )


def build_qvalue(net: str, graph: EntityGraph, action_spec, hidden=(256, 128), mlp=(256, 256)):
    """A Q ``TensorDictModule`` writing ``state_action_value`` (GN → 64-d global → MLP, or MLP)."""
    keys, n_actions = obs_keys(net), action_spec.shape[-1]
    q = (
        GNQValue(graph, n_actions, hidden, mlp=mlp)
        if net == "gn"
        else MLPQValue(graph.obs_dim, n_actions, mlp)
    )
    return TensorDictModule(q, in_keys=[*keys, "action"], out_keys=["state_action_value"])


def build_actor_critic(net: str, graph: EntityGraph, action_spec, hidden=(256, 128), mlp=(256, 256)):
    """``(actor, qvalue)``: :func:`build_actor` and :func:`build_qvalue`."""
    return build_actor(net, graph, action_spec, hidden, mlp), build_qvalue(
        net, graph, action_spec, hidden, mlp
    )

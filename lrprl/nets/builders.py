"""Actor and critic ``TensorDictModule``s for SAC, graph (``gn``) or flat (``mlp``).

Policy (paper §3): ``(μ, log σ) = f(s)``, ``log σ`` clamped to [-20, 2], ``a = tanh(μ + σ ξ)``,
deterministic action ``tanh(μ)``. Q (twin: two built per run): GN → 64-d global (no activation)
→ ``[·, a]`` → 256-256 ReLU → 1; the MLP baselines are 256-256 ReLU throughout.

The GN's variants (``net.gn_block``, ``net.gn_readout``, ``net.gn_identity``, the widths
``net.gn_hidden``: :class:`~lrprl.nets.gn.GraphNetwork`) apply to the actor and the critic's GN
alike (the critic's readout is always its pooled 64-d global). ``net.critic=mlp`` gives a GN
actor the flat MLP critic (a labelled choice: the critic's GN passes are most of a GN-SAC
update's arithmetic).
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
    """Graph → (μ, σ): a :class:`GraphNetwork` with a ``loc`` and a ``log_std`` head (global φu
    heads, or one per joint with ``readout="joint"``)."""

    def __init__(self, graph: EntityGraph, n_actions: int, hidden=(256, 128), **variant):
        super().__init__()
        self.gn = gn_of(graph, {"loc": n_actions, "log_std": n_actions}, hidden, **variant)
        self.gaussian = GaussianHead()

    def forward(self, edges, nodes, globals_):
        return self.gaussian(*self.gn(edges, nodes, globals_))


class GNQValue(nn.Module):
    """``Q(s, a) = MLP([GN(s), a])``. The stacked SAC loss calls ``gn`` and ``mlp`` apart, as
    :meth:`forward` composes them, to reuse ``GN(s)`` across actions (``StackedSACLoss.twin_q``)."""

    def __init__(
        self, graph: EntityGraph, n_actions: int, hidden=(256, 128), embed=64, mlp=(256, 256), **variant
    ):
        super().__init__()
        variant = variant | {"readout": "global"}
        self.gn = gn_of(graph, {"embedding": embed}, hidden, **variant)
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


def gn_of(graph: EntityGraph, heads: dict[str, int], hidden, **variant) -> GraphNetwork:
    """A :class:`GraphNetwork` over the robot's body graph; ``variant``: ``block``, ``readout``,
    ``identity``. A joint readout reads action i at the edge of the link its joint moves."""
    readout = variant.get("readout", "global")
    edges = slots = None
    if readout == "joint":
        edges = [graph.edge_entities.index(name) for name in graph.action_names]
        slots = [edges[:i].count(k) for i, k in enumerate(edges)]
    return GraphNetwork(
        graph.senders,
        graph.receivers,
        graph.n_nodes,
        edge_dim=graph.edge_dim,
        node_dim=0,
        global_dim=len(graph.global_index),
        heads=heads,
        hidden=hidden,
        output_edges=edges,
        output_slots=slots,
        **variant,
    )


NETS = ("gn", "mlp")


def obs_keys(net: str) -> list:
    if net not in NETS:
        raise ValueError(f"unknown net {net!r}; valid: {', '.join(NETS)}")
    return GRAPH_KEYS if net == "gn" else ["observation"]


def net_options(net: dict) -> dict:
    """The builders' keyword arguments from a run's ``net`` config (absent keys: defaults)."""
    return {
        "hidden": tuple(net.get("gn_hidden", (256, 128))),
        "mlp": tuple(net.get("mlp_hidden", (256, 256))),
        "block": net.get("gn_block", "simplified"),
        "readout": net.get("gn_readout", "global"),
        "identity": bool(net.get("gn_identity", False)),
        "critic": critic_kind(net),
    }


def critic_kind(net: dict) -> str:
    """The critic's net: ``net.critic``, else the actor's ``net.kind``."""
    return net.get("critic") or net["kind"]


def build_actor(
    net: str, graph: EntityGraph, action_spec, hidden=(256, 128), mlp=(256, 256), critic=None, **variant
):
    """A TorchRL ``ProbabilisticActor`` (TanhNormal) around a GN or MLP policy.

    ``net="gn"`` reads the ``"graph"`` keys, ``net="mlp"`` reads ``"observation"``; ``variant``:
    the GN's ``block``, ``readout``, ``identity`` (:func:`gn_of`). ``critic`` is ignored (the
    :func:`net_options` of a run serve both builders).
    """
    keys, n_actions = obs_keys(net), action_spec.shape[-1]
    policy = (
        GNPolicy(graph, n_actions, hidden, **variant)
        if net == "gn"
        else MLPPolicy(graph.obs_dim, n_actions, mlp)
    )
    return ProbabilisticActor(
        TensorDictModule(policy, in_keys=keys, out_keys=["loc", "scale"]),
        in_keys=["loc", "scale"],
        spec=action_spec,
        distribution_class=TanhNormal,
        distribution_kwargs={"low": action_spec.space.low, "high": action_spec.space.high},
        return_log_prob=False,
    )


def build_qvalue(
    net: str, graph: EntityGraph, action_spec, hidden=(256, 128), mlp=(256, 256), critic=None, **variant
):
    """A Q ``TensorDictModule`` writing ``state_action_value`` (GN → 64-d global → MLP, or MLP);
    ``critic`` (default: ``net``) picks which."""
    kind = critic or net
    keys, n_actions = obs_keys(kind), action_spec.shape[-1]
    q = (
        GNQValue(graph, n_actions, hidden, mlp=mlp, **variant)
        if kind == "gn"
        else MLPQValue(graph.obs_dim, n_actions, mlp)
    )
    return TensorDictModule(q, in_keys=[*keys, "action"], out_keys=["state_action_value"])


def build_actor_critic(
    net: str, graph: EntityGraph, action_spec, hidden=(256, 128), mlp=(256, 256), **options
):
    """``(actor, qvalue)``: :func:`build_actor` and :func:`build_qvalue`."""
    return build_actor(net, graph, action_spec, hidden, mlp, **options), build_qvalue(
        net, graph, action_spec, hidden, mlp, **options
    )

"""Attribution methods side by side on the same states: each entity's relevance to each action.

Every method explains the mean head ``μ_i(s)`` of a trained policy (what LRP explains, paper
eq. 6) for each action ``i`` as a function of the flat observation ``s`` — the GN reads the graph
that :class:`~lrprl.envs.transforms.ToGraph` gathers from ``s``, so the methods see one input for
both kinds of network. A method's value for an entity is the sum over the entity's observation
dims (``graph.obs_indices``); the result is ``[B, h, C]``, the layout of
:attr:`lrprl.lrp.Explanation.entities`.

Methods (``METHODS``), against one reference state ``x̄`` where they need one:

* ``lrp_epsilon``, ``lrp_alphabeta``, ``lrp_zplus`` — the project's LRP engine (ε ≈ LRP-0, the
  paper's and the authors' choice; αβ with α=2, β=1; z⁺), measured against the zero input;
* ``lrp_reference`` — the reference-aware LRP of :class:`~lrprl.lrp.LRP` (``reference=x̄``):
  ``Σ_c R_ic = μ_i(s) − μ_i(x̄)``;
* ``gradient_x_input``, ``saliency`` (``|∂μ_i/∂s|``), ``integrated_gradients`` (from ``x̄``, 32
  steps), ``deeplift`` (rescale rule, from ``x̄``) and ``shapley_sampling`` (the entities as
  players, an absent entity at ``x̄``; 25 permutations, fixed per action, summed by captum in
  float32) — captum (Kokhlikyan et al. 2020), whose
  ``deeplift`` and ``gradient_x_input`` are also the oracles of ``lrp_reference`` and LRP-0.

Methods of an agent whose critics are kept (``CRITIC_METHODS``, ``critics=(Q₁, Q₂)``), each one
score per state and entity (``[B, 1, C]``) of what the agent's *future* depends on:

* ``critic_advantage`` — the one-step advantage loss of replacing entity c by the reference,
  ``min_i Q_i(s, tanh μ(s)) − min_i Q_i(s, tanh μ(s̃_c))``: the critic's estimate of what the
  perturbed action costs from this state on (the performance-difference lemma, Kakade & Langford
  2002, to first order; one critic evaluation per state and entity, no episodes);
* ``lrp_value`` — LRP-ε of the state value ``V(s) = Q₁(s, tanh μ(s))`` to the entities, through
  both of its paths (the critic's state input and the action the actor takes: :class:`StateValue`);
* ``integrated_gradients_value`` — captum's integrated gradients of the same ``V`` from ``x̄``.
"""

from __future__ import annotations

import warnings

import torch
from tensordict import TensorDict
from torch import nn

from lrprl.envs.entities import EntityGraph
from lrprl.envs.transforms import ToGraph
from lrprl.lrp import LRP, make_rule
from lrprl.lrp.engine import first_output, policy_module
from lrprl.nets.builders import GNPolicy, GNQValue

LRP_RULES = {"lrp_epsilon": "epsilon", "lrp_alphabeta": "alphabeta", "lrp_zplus": "zplus"}
CAPTUM = ("gradient_x_input", "saliency", "integrated_gradients", "deeplift", "shapley_sampling")
METHODS = (*LRP_RULES, "lrp_reference", *CAPTUM)
CRITIC_METHODS = ("critic_advantage", "lrp_value", "integrated_gradients_value")
UNSIGNED = ("saliency",)  # a magnitude per input: its scores are means of magnitudes anyway


class FlatPolicy(nn.Module):
    """``s ↦ μ(s)``: a trained policy's mean head as a function of the flat observation (the GN's
    graph gathered from ``s`` inside, so gradients reach ``s``)."""

    def __init__(self, actor, graph: EntityGraph):
        super().__init__()
        self.policy = policy_module(actor)
        self.to_graph = ToGraph(graph) if isinstance(self.policy, GNPolicy) else None

    def inputs(self, obs: torch.Tensor) -> TensorDict:
        """The policy's input keys for observations ``obs`` ``[B, D]`` (what the env's transforms
        would have written)."""
        td = TensorDict({"observation": obs}, batch_size=obs.shape[:-1])
        if self.to_graph is not None:
            edges, nodes, globals_ = self.to_graph.graph_of(obs)
            td["graph"] = TensorDict({"edges": edges, "nodes": nodes, "globals": globals_}, obs.shape[:-1])
        return td

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        if self.to_graph is None:
            return first_output(self.policy(obs))
        return first_output(self.policy(*self.to_graph.graph_of(obs)))


class StateValue(nn.Module):
    """``s ↦ V(s) = Q(s, tanh μ(s))`` ``[B, 1]``: a critic of the policy's own deterministic
    action, a function of the flat observation through both of its paths (the GN critic's graph
    gathered from ``s`` inside, as :class:`FlatPolicy` does for the policy)."""

    def __init__(self, actor, critic, graph: EntityGraph):
        super().__init__()
        self.policy = FlatPolicy(actor, graph)
        self.q = getattr(critic, "module", critic)  # (the Q net inside its TensorDictModule)
        self.squash = nn.Tanh()
        self.to_graph = ToGraph(graph) if isinstance(self.q, GNQValue) else None

    def q_of(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """``Q(s, a)`` ``[B, 1]`` on flat observations."""
        inputs = self.to_graph.graph_of(obs) if self.to_graph is not None else (obs,)
        return self.q(*inputs, action)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.q_of(obs, self.squash(self.policy(obs)))


@torch.no_grad()
def critic_advantage(actor, critics, graph: EntityGraph, obs: torch.Tensor, reference: torch.Tensor):
    """``[B, 1, C]``: ``min_i Q_i(s, tanh μ(s)) − min_i Q_i(s, tanh μ(s̃_c))`` with ``s̃_c`` the
    state with entity c's dims at ``reference`` (what the agent sees; the critic judges the
    action it then takes from the true state)."""
    values = [StateValue(actor, q, graph) for q in critics]
    policy = values[0].policy

    def q_min(action):
        return torch.minimum(*[v.q_of(obs, action) for v in values]).squeeze(-1)

    base = q_min(torch.tanh(policy(obs)))
    columns = []
    for e in graph.entities:
        seen = obs.clone()
        seen[..., list(graph.obs_indices[e])] = reference[list(graph.obs_indices[e])]
        columns.append(base - q_min(torch.tanh(policy(seen))))
    return torch.stack(columns, -1).unsqueeze(1)


def per_entity(values: torch.Tensor, graph: EntityGraph) -> torch.Tensor:
    """``[..., D] → [..., C]``: the sum of each entity's observation dims."""
    return torch.stack([values[..., list(graph.obs_indices[e])].sum(-1) for e in graph.entities], -1)


def entity_mask(graph: EntityGraph) -> torch.Tensor:
    """``[D]`` the entity index of each observation dim (``C`` for a dim of no entity)."""
    mask = torch.full((graph.obs_dim,), len(graph.entities), dtype=torch.long)
    for c, e in enumerate(graph.entities):
        mask[list(graph.obs_indices[e])] = c
    return mask


def attribute(
    method: str, actor, graph: EntityGraph, obs: torch.Tensor, reference: torch.Tensor, critics=None
) -> torch.Tensor:
    """``[B, h, C]``: ``method``'s relevance of each entity for each action, on states ``obs``
    ``[B, D]`` (in the policy's dtype), against the reference state ``reference`` ``[D]``; a
    critic method's (``critics``: the agent's twin Q TensorDictModules) ``[B, 1, C]``."""
    if method in CRITIC_METHODS:
        if critics is None:
            raise ValueError(f"{method} needs the agent's critics (critic.pt)")
        if method == "critic_advantage":
            return critic_advantage(actor, critics, graph, obs, reference)
        value = StateValue(actor, critics[0], graph)
        if method == "lrp_value":
            return LRP(value, graph, make_rule("epsilon"), track_absorbed=False)(f_inputs(obs)).entities
        return _captum("integrated_gradients", value, graph, obs, reference, 0).unsqueeze(1)
    if method not in METHODS:
        raise ValueError(
            f"unknown attribution method {method!r}; valid: {', '.join(METHODS + CRITIC_METHODS)}"
        )
    f = FlatPolicy(actor, graph)
    if method in LRP_RULES or method == "lrp_reference":
        if method == "lrp_reference":  # ε = 0: a unit whose input does not change passes nothing
            rule, ref = make_rule("epsilon", epsilon=0.0), f.inputs(reference)
        else:
            rule, ref = make_rule(LRP_RULES[method]), None
        return LRP(actor, graph, rule, track_absorbed=False, reference=ref)(f.inputs(obs)).entities
    return torch.stack(
        [_captum(method, f, graph, obs, reference, i) for i in range(len(graph.action_names))], 1
    )


def f_inputs(obs: torch.Tensor) -> TensorDict:
    """Flat observations as the ``observation`` key (what a flat network reads)."""
    return TensorDict({"observation": obs}, batch_size=obs.shape[:-1])


def _captum(method: str, f: nn.Module, graph: EntityGraph, obs, reference, target: int) -> torch.Tensor:
    """``[B, C]``: one captum method for the action ``target``."""
    import captum.attr as ca

    with warnings.catch_warnings():  # captum's notes on the hooks it sets and on requires_grad
        warnings.simplefilter("ignore", UserWarning)
        return _captum_method(ca, method, f, graph, obs, reference, target)


def _captum_method(ca, method, f, graph, obs, reference, target):
    baselines = reference.expand_as(obs)
    if method == "shapley_sampling":  # one player per entity: captum gives each of its dims its value
        mask = entity_mask(graph)
        with torch.random.fork_rng():  # the same permutations every call (captum draws from torch's RNG)
            torch.manual_seed(target)
            values = ca.ShapleyValueSampling(f).attribute(
            obs, baselines=baselines, target=target, feature_mask=mask.unsqueeze(0), n_samples=25,
            perturbations_per_eval=len(graph.entities) + 1,
        )  # fmt: skip
        first = [graph.obs_indices[e][0] for e in graph.entities]
        return values[:, first].to(obs.dtype)  # captum sums the permutations in float32
    if method == "gradient_x_input":
        values = ca.InputXGradient(f).attribute(obs, target=target)
    elif method == "saliency":
        values = ca.Saliency(f).attribute(obs, target=target, abs=True)
    elif method == "integrated_gradients":
        values = ca.IntegratedGradients(f).attribute(obs, baselines=baselines, target=target, n_steps=32)
    else:  # deeplift
        values = ca.DeepLift(f).attribute(obs, baselines=baselines, target=target)
    return per_entity(values.detach(), graph)

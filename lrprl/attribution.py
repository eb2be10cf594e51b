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
from lrprl.nets.builders import GNPolicy

LRP_RULES = {"lrp_epsilon": "epsilon", "lrp_alphabeta": "alphabeta", "lrp_zplus": "zplus"}
CAPTUM = ("gradient_x_input", "saliency", "integrated_gradients", "deeplift", "shapley_sampling")
METHODS = (*LRP_RULES, "lrp_reference", *CAPTUM)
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
    method: str, actor, graph: EntityGraph, obs: torch.Tensor, reference: torch.Tensor
) -> torch.Tensor:
    """``[B, h, C]``: ``method``'s relevance of each entity for each action, on states ``obs``
    ``[B, D]`` (in the policy's dtype), against the reference state ``reference`` ``[D]``."""
    if method not in METHODS:
        raise ValueError(f"unknown attribution method {method!r}; valid: {', '.join(METHODS)}")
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


def _captum(method: str, f: FlatPolicy, graph: EntityGraph, obs, reference, target: int) -> torch.Tensor:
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

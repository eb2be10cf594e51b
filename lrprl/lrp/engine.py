"""The LRP engine: relevance of every action element to every input feature, batched.

``LRP(actor, graph, rule)(td)`` runs the policy once on a batch of states with a rule attached to
each of its modules by type (:mod:`lrprl.lrp.composites`: Linear → the rule, a GN mean
aggregation → its proportional rule, activations pass), seeds the relevance at the mean head
before the tanh, ``r^(i) = μ ⊙ e_i`` (paper eq. 6; ``seed_at="mean"``, as the authors' code) or
at the executed action ``r^(i) = tanh(μ) ⊙ e_i`` (``seed_at="action"``, Algorithm 1's ``a_t``;
the tanh is elementwise, so it passes relevance) for all h actions at once, and propagates it
back through the network's own graph (:mod:`lrprl.lrp.hooks`: ``cat`` splits it, an index
scatters it back, a broadcast sums it; paper eq. 7). No architecture is written out here: any
GN variant (:class:`~lrprl.nets.gn.GraphNetwork`: either block, any depth, either readout), an
MLP, or a network from elsewhere made of modules the composite knows is explained alike.

Reference-aware relevance (``reference=`` a state x̄): the ε-rule applied to *differences* from
the reference's own pass, ``z_ij = (x_i − x̄_i) w_ij`` over ``z_j − z̄_j`` (the bias cancels), the
mean aggregations likewise, seeded at ``μ(x) − μ(x̄)``; the activations still pass relevance.
This is DeepLIFT's rescale rule (Shrikumar et al. 2017; Ancona et al. 2018 on its equivalence to
ε-LRP with a baseline), so an input's relevance is its share of the output's change from x̄, not
from the zero input, and ``Σ_inputs R_i = μ_i(x) − μ_i(x̄)`` up to the ε share (tested against
captum's DeepLift).

``Explanation.absorbed`` is what the inputs did not receive, ``output − Σ_inputs R`` (the biases'
and ε's shares, and a constant input's such as a GN's identity one-hot). With ``bias="spread"``
the bias shares go to each layer's real inputs: structural zeros — the graph's edge padding, a
mean over no edges — are found by a pass on indicators of the inputs
(:func:`~lrprl.lrp.composites.structural_zero_masks`).

Input relevance is then summed per entity: an edge's features (and its padding, which gets
none) belong to that link's entity, the globals to the goal; for a flat policy each observation
dim belongs to its entity.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictModuleBase, TensorDictSequential
from torch import nn

from lrprl.envs.entities import GOAL, EntityGraph
from lrprl.envs.transforms import EDGES, GLOBALS, NODES
from lrprl.lrp.composites import DEFAULT, Context, passes, rules_of, structural_zero_masks
from lrprl.lrp.hooks import Recorder, Replayed, check_routing
from lrprl.lrp.rules import Epsilon
from lrprl.nets.builders import GNPolicy

SEED_AT = ("mean", "action")
RECORDED_CHUNKS = 16  # chunks whose forward pass is recorded at once (bounds the recording's memory)


@dataclass
class Explanation:
    """Relevances for a batch ``*B`` of states and h actions (leading axis = explained action).

    ``inputs``: the relevance of each network input (``edges``/``nodes``/``globals`` or
    ``observation``), ``[h, *B, ...]``; ``entities`` ``[*B, h, C]`` summed per entity (columns in
    ``entity_names`` order); ``output`` ``[*B, h]`` the explained values (μ_i, or tanh μ_i with
    ``seed_at="action"``; with a reference, their change from it); ``absorbed``
    ``[*B, h]`` the relevance the biases (and ε) took.
    """

    inputs: dict[str, torch.Tensor]
    entities: torch.Tensor
    entity_names: tuple[str, ...]
    output: torch.Tensor
    absorbed: torch.Tensor | None

    def _reshape(self, batch) -> Explanation:
        """From one flat batch axis back to the states' batch shape."""
        batch = tuple(batch)
        h = self.output.shape[-1]
        self.inputs = {k: v.reshape(h, *batch, *v.shape[2:]) for k, v in self.inputs.items()}
        self.entities = self.entities.reshape(*batch, *self.entities.shape[1:])
        self.output = self.output.reshape(*batch, h)
        if self.absorbed is not None:
            self.absorbed = self.absorbed.reshape(*batch, h)
        return self


def explained_module(actor) -> tuple[nn.Module, list]:
    """``(module, input keys)``: the network inside a TorchRL actor that maps the observation
    tensors to the mean (its TensorDictModule writing ``loc``), or a bare policy module (a
    :class:`~lrprl.nets.builders.GNPolicy` reads the graph keys, any other the ``observation``)."""
    for m in actor.modules():  # (the actor itself first)
        if (
            isinstance(m, TensorDictModule)
            and not isinstance(m, TensorDictSequential)
            and "loc" in m.out_keys
        ):
            return m.module, list(m.in_keys)
    if isinstance(actor, TensorDictModuleBase):
        raise TypeError(f"no module writing 'loc' inside {type(actor).__name__}")
    return actor, [EDGES, NODES, GLOBALS] if isinstance(actor, GNPolicy) else ["observation"]


def policy_module(actor) -> nn.Module:
    """The network :func:`explained_module` finds."""
    return explained_module(actor)[0]


def seed_relevance(loc: torch.Tensor) -> torch.Tensor:
    """``R[i, ..., j] = δ_ij μ_j``: one explained action per slice of the leading axis."""
    h = loc.shape[-1]
    return torch.diag_embed(loc).movedim(-2, 0) if h else loc.unsqueeze(0)


def first_output(output) -> torch.Tensor:
    """A network's explained output: its first, where it returns several (``(μ, σ)``)."""
    return output[0] if isinstance(output, tuple | list) else output


class LRP:
    """Explain a TorchRL actor (or bare policy module) with one rule for every Linear layer and
    the composite's rules for the other modules (module docstring).

    Usage::

        lrp = LRP(actor, graph, Epsilon())
        ex = lrp(td)                # td holds the actor's input keys for a batch of states
        ex.entities                 # [*B, h, C]
    """

    def __init__(
        self,
        actor,
        graph: EntityGraph,
        rule=None,
        track_absorbed: bool = True,
        chunk_size: int = 128,
        seed_at: str = "mean",
        reference: TensorDictBase | None = None,
        composite: dict = DEFAULT,
    ):
        if seed_at not in SEED_AT:
            raise ValueError(f"unknown seed_at {seed_at!r}; valid: {', '.join(SEED_AT)}")
        self.actor, self.graph, self.rule, self.seed_at = actor, graph, rule or Epsilon(), seed_at
        if reference is not None and not isinstance(self.rule, Epsilon):
            raise ValueError(
                f"a reference-aware relevance uses the ε-rule on differences (DeepLIFT's rescale rule), not {type(self.rule).__name__}"
            )
        self.reference = reference  # one state (batch []) with the actor's input keys, or None
        self.policy, self.keys = explained_module(actor)
        self.rules = rules_of(self.policy, composite)  # refuses a module it has no rule for
        self.modules = {name: self.policy.get_submodule(name) for name in self.rules}
        self.recorded = {n: m for n, m in self.modules.items() if self.rules[n] is not passes}
        self.bias = getattr(self.rule, "bias", "absorb")
        self.track = track_absorbed  # False: Explanation.absorbed is None
        self.checked = False  # the routing between the modules, checked at the first pass
        self.masks = None  # the Linear layers' real inputs (bias="spread"), from the first pass
        # states per pass: action-wide relevance tensors are h × larger than activations, and
        # chunks that stay in cache are faster than one huge batch (bench/lrp_throughput.py)
        self.chunk_size = chunk_size

    @torch.no_grad()
    def __call__(self, td: TensorDictBase) -> Explanation:
        """Explain every state of ``td`` (any batch shape): the policy's forward pass recorded
        for up to :data:`RECORDED_CHUNKS` chunks at a time, relevance propagated ``chunk_size``
        states at a time.

        Relevance is computed in the policy's dtype (``policy.double()`` for float64): the
        states are cast to it."""
        flat = td.reshape(-1)
        n, block = flat.shape[0], self.chunk_size * RECORDED_CHUNKS
        parts = [part for i in range(0, max(n, 1), block) for part in self._explain(flat[i : i + block])]
        if len(parts) == 1:
            return parts[0]._reshape(td.batch_size)
        return Explanation(
            inputs={k: torch.cat([p.inputs[k] for p in parts], 1) for k in parts[0].inputs},
            entities=torch.cat([p.entities for p in parts], 0),
            entity_names=parts[0].entity_names,
            output=torch.cat([p.output for p in parts], 0),
            absorbed=None if parts[0].absorbed is None else torch.cat([p.absorbed for p in parts], 0),
        )._reshape(td.batch_size)

    @property
    def names(self) -> list[str]:
        """The input names of :attr:`Explanation.inputs` (``edges``, …, or ``observation``)."""
        return [k if isinstance(k, str) else k[-1] for k in self.keys]

    def _explain(self, td: TensorDictBase) -> list[Explanation]:
        """One recorded pass over ``td``'s states, then one replay and backward pass per chunk."""
        policy = self.policy
        dtype = next(policy.parameters()).dtype
        ctx = Context(self.rule, masks=self._masks(dtype))
        if self.reference is not None:  # every rule's x, z become differences from x̄'s pass
            with Recorder(self.recorded) as ctx.reference:
                loc_ref = first_output(
                    policy(*[self.reference.get(k).to(dtype).unsqueeze(0) for k in self.keys])
                )
        inputs = [td.get(k).to(dtype) for k in self.keys]
        with Recorder(self.recorded) as recorded:
            loc = first_output(policy(*inputs))
        explained = loc if self.seed_at == "mean" else torch.tanh(loc)
        if self.reference is not None:
            explained = explained - (loc_ref if self.seed_at == "mean" else torch.tanh(loc_ref))
        h, n = explained.shape[-1], explained.shape[0]
        rules = {name: self._bound(ctx, name) if name in self.recorded else None for name in self.rules}
        parts = []
        with torch.enable_grad(), Replayed(self.modules, rules, recorded, h) as replay:
            for i in range(0, max(n, 1), self.chunk_size):
                chunk = replay.select(slice(i, i + self.chunk_size))
                # the chunk's inputs along the action axis: views, no copy
                copies = [x[chunk].expand(h, *x[chunk].shape).requires_grad_(True) for x in inputs]
                replayed = first_output(policy(*copies))
                if not self.checked:
                    check_routing(replayed, policy)
                    self.checked = True
                seed = seed_relevance(explained[chunk])
                grads = torch.autograd.grad(replayed, copies, seed, allow_unused=True)
                parts.append(self._explanation(copies, grads, explained[chunk]))
        return parts

    def _explanation(self, copies, grads, explained) -> Explanation:
        r_inputs = {
            name: torch.zeros_like(x) if g is None else g for name, x, g in zip(self.names, copies, grads)
        }
        absorbed = None
        if self.track:
            total = sum(r.flatten(2).sum(-1) for r in r_inputs.values())  # [h, B]
            absorbed = explained - total.movedim(0, -1)
        return Explanation(
            inputs=r_inputs,
            entities=self.per_entity(r_inputs).movedim(0, -2),
            entity_names=self.graph.entities,
            output=explained,
            absorbed=absorbed,
        )

    def _bound(self, ctx: Context, name: str):
        """The composite's rule of module ``name``, bound to this pass."""
        rule, module = self.rules[name], self.modules[name]
        return lambda call, x, z, r: rule(ctx, name, call, module, x, z, r)

    def _masks(self, dtype) -> dict:
        """The structural-zero masks for ``bias="spread"`` (computed once), else none."""
        if self.bias != "spread":
            return {}
        if self.masks is None:
            linears = [n for n, m in self.policy.named_modules() if isinstance(m, nn.Linear)]
            self.masks = structural_zero_masks(self.policy, linears, self._live_inputs(dtype))
        return self.masks

    def _live_inputs(self, dtype) -> list[torch.Tensor]:
        """One state's indicator inputs: 1 for every real feature, 0 at the graph's edge padding."""
        g, live = self.graph, []
        for key in self.keys:
            if key == EDGES:
                live.append(torch.as_tensor(g.edge_index >= 0, dtype=dtype).unsqueeze(0))
            elif key == NODES:
                live.append(torch.ones(1, g.n_nodes, 0, dtype=dtype))
            elif key == GLOBALS:
                live.append(torch.ones(1, len(g.global_index), dtype=dtype))
            else:
                live.append(torch.ones(1, g.obs_dim, dtype=dtype))
        return live

    # -- inputs to entities ----------------------------------------------------------------------

    def per_entity(self, r_inputs: dict[str, torch.Tensor]) -> torch.Tensor:
        """``[h, *B, C]``: each input's relevance summed over the entity it belongs to."""
        g = self.graph
        if "observation" in r_inputs:
            r = r_inputs["observation"]
            return torch.stack([r[..., list(g.obs_indices[e])].sum(-1) for e in g.entities], -1)
        per_edge = r_inputs["edges"].sum(-1)  # [h, *B, E]
        columns = []
        for e in g.entities:
            if e == GOAL:
                columns.append(r_inputs["globals"].sum(-1))
            else:
                columns.append(per_edge[..., g.edge_entities.index(e)])
        return torch.stack(columns, -1)

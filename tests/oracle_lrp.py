"""The hand-written LRP engine of lrprl 0.2, kept as the oracle of the module-following engine
(tests/test_lrp_oracle.py): it walks the paper's GN (two simplified blocks, global readout) and
the MLP backwards by their submodule names. Not part of the package."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torch import nn

from lrprl.envs.entities import GOAL, EntityGraph
from lrprl.envs.transforms import EDGES, GLOBALS, NODES
from lrprl.lrp.engine import Explanation, seed_relevance  # (the result's layout, shared)
from lrprl.lrp.rules import Epsilon, aggregation
from lrprl.nets.builders import GNPolicy, MLPPolicy
from lrprl.nets.gn import GNBlock, MeanAggregation

RECORDED = (nn.Linear, MeanAggregation)


class Recorder:
    def __init__(self, module: nn.Module):
        self.module = module
        self.inputs: dict[str, torch.Tensor] = {}
        self.outputs: dict[str, torch.Tensor] = {}
        self._handles = []

    def __enter__(self) -> Recorder:
        for name, sub in self.module.named_modules():
            if isinstance(sub, RECORDED):
                self._handles.append(sub.register_forward_hook(self._hook(name)))
        return self

    def _hook(self, name):
        def store(module, args, output):
            if name in self.inputs:
                raise RuntimeError(
                    f"{name} was called twice in one forward pass; LRP needs one call per module"
                )
            self.inputs[name] = args[0].detach()
            self.outputs[name] = output.detach()

        return store

    def __exit__(self, *exc):
        for handle in self._handles:
            handle.remove()
        self._handles.clear()


SEED_AT = ("mean", "action")


def policy_module(actor) -> nn.Module:
    """The GNPolicy/MLPPolicy inside a TorchRL ProbabilisticActor (or the module itself)."""
    for m in actor.modules():
        if isinstance(m, GNPolicy | MLPPolicy):
            return m
    raise TypeError(f"no GN or MLP policy inside {type(actor).__name__}")


class OracleLRP:
    """Explain a TorchRL actor (or bare GN/MLP policy) with one rule for every Linear layer.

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
        chunk_size: int = 64,
        seed_at: str = "mean",
        reference: TensorDictBase | None = None,
    ):
        if seed_at not in SEED_AT:
            raise ValueError(f"unknown seed_at {seed_at!r}; valid: {', '.join(SEED_AT)}")
        self.actor, self.graph, self.rule, self.seed_at = actor, graph, rule or Epsilon(), seed_at
        if reference is not None and not isinstance(self.rule, Epsilon):
            raise ValueError(
                f"a reference-aware relevance uses the ε-rule on differences (DeepLIFT's rescale rule), not {type(self.rule).__name__}"
            )
        self.reference = reference  # one state (batch []) with the actor's input keys, or None
        self.policy = policy_module(actor)
        self.bias = getattr(self.rule, "bias", "absorb")
        self.masks = _real_inputs(self.policy, graph) if isinstance(self.policy, GNPolicy) else {}
        self.epsilon = getattr(self.rule, "epsilon", 1e-9)
        self.track = track_absorbed  # False: skip the bias bookkeeping (Explanation.absorbed is None)
        # states per pass: action-wide relevance tensors are h × larger than activations, and
        # chunks that stay in cache are faster than one huge batch (bench/lrp_throughput.py)
        self.chunk_size = chunk_size

    @torch.no_grad()
    def __call__(self, td: TensorDictBase) -> Explanation:
        """Explain every state of ``td`` (any batch shape); processed ``chunk_size`` states at a time.

        Relevance is computed in the policy's dtype (``policy.double()`` for float64): the
        states are cast to it."""
        flat = td.reshape(-1)
        n = flat.shape[0]
        if n <= self.chunk_size:
            return self._explain(flat)._reshape(td.batch_size)
        parts = [self._explain(flat[i : i + self.chunk_size]) for i in range(0, n, self.chunk_size)]
        return Explanation(
            inputs={k: torch.cat([p.inputs[k] for p in parts], 1) for k in parts[0].inputs},
            entities=torch.cat([p.entities for p in parts], 0),
            entity_names=parts[0].entity_names,
            output=torch.cat([p.output for p in parts], 0),
            absorbed=None if parts[0].absorbed is None else torch.cat([p.absorbed for p in parts], 0),
        )._reshape(td.batch_size)

    def _explain(self, td: TensorDictBase) -> Explanation:
        policy = self.policy
        if isinstance(policy, GNPolicy):
            keys = {"edges": EDGES, "nodes": NODES, "globals": GLOBALS}
        else:
            keys = {"observation": "observation"}
        dtype = next(policy.parameters()).dtype
        inputs = [td.get(k).to(dtype) for k in keys.values()]
        with Recorder(policy) as rec:
            loc, _ = policy(*inputs)
        explained = loc if self.seed_at == "mean" else torch.tanh(loc)
        if self.reference is not None:  # from here on every recorded tensor is a difference from x̄
            with Recorder(policy) as at_reference:
                loc_ref, _ = policy(*[self.reference.get(k).to(dtype).unsqueeze(0) for k in keys.values()])
            explained = explained - (loc_ref if self.seed_at == "mean" else torch.tanh(loc_ref))
            rec = _Difference(rec, at_reference)
        relevance = seed_relevance(explained)
        absorbed = (
            torch.zeros(relevance.shape[:-1], dtype=loc.dtype, device=loc.device) if self.track else None
        )
        if isinstance(policy, GNPolicy):
            r_inputs, absorbed = self._gn(policy, rec, relevance, absorbed)
        else:
            r_inputs, absorbed = self._mlp(policy, rec, relevance, absorbed)
        r_inputs = dict(zip(keys, r_inputs))
        return Explanation(
            inputs=r_inputs,
            entities=self.per_entity(r_inputs).movedim(0, -2),
            entity_names=self.graph.entities,
            output=explained,
            absorbed=None if absorbed is None else absorbed.movedim(0, -1),
        )

    # -- propagation through the architectures -------------------------------------------------

    def _linear(self, rec: Recorder, name: str, relevance, absorbed):
        """The rule of the Linear layer ``name`` on its recorded input and output."""
        layer = self.policy.get_submodule(name)
        x, z = rec.inputs[name], rec.outputs[name]
        r, a = self.rule.linear(
            x,
            layer.weight,
            None if self.reference is not None else layer.bias,  # z − z̄: the bias cancels
            relevance,
            z=z,
            track=self.track,
            inplace=True,
            mask=self.masks.get(name),
        )
        return r, _accumulate(absorbed, a)

    def _aggregate(self, rec: Recorder, name: str, relevance, absorbed):
        """The proportional rule of the mean aggregation ``name``."""
        agg = self.policy.get_submodule(name)
        r, a = aggregation(
            agg,
            rec.inputs[name],
            relevance,
            self.epsilon,
            y=rec.outputs[name],
            track=self.track,
            inplace=True,
            bias=self.bias,
        )
        return r, _accumulate(absorbed, a)

    def _gn(self, policy: GNPolicy, rec: Recorder, r_loc, absorbed):
        b1, b2 = policy.gn.block1, policy.gn.block2
        r, absorbed = self._linear(rec, "gn.heads.loc", r_loc, absorbed)
        # block 2 has no φu: the heads read [u', ρv→u(V''), ρe→u(E'')]
        r_u1, r_vbar, r_ebar = r.split([b2.global_in, b2.phi_v.out_features, b2.phi_e.out_features], -1)
        r_e1, r_v1, absorbed = self._block("gn.block2", b2, rec, r_vbar, r_ebar, None, absorbed)
        # block 1, with φu: u' = relu(φu([u, ρv→u(V'), ρe→u(E')]))
        r_cat, absorbed = self._linear(rec, "gn.block1.phi_u", r_u1, absorbed)
        r_u0, r_vbar, r_ebar = r_cat.split([b1.global_in, b1.phi_v.out_features, b1.phi_e.out_features], -1)
        # what block 2 handed back to block 1's outputs (E', V') joins block 1's own global paths
        r_e0, r_v0, absorbed = self._block("gn.block1", b1, rec, r_vbar, r_ebar, (r_e1, r_v1), absorbed)
        return [r_e0, r_v0, r_u0], absorbed

    def _block(self, name, block: GNBlock, rec, r_vbar, r_ebar, r_out, absorbed):
        """From the relevance of ``ρv→u(V')``, ``ρe→u(E')`` (and of ``E'``, ``V'`` from the block
        above, ``r_out``) back to this block's input edges and nodes."""
        p = name + "."
        r_v, absorbed = self._aggregate(rec, p + "rho_v_u", r_vbar.unsqueeze(-2), absorbed)
        r_e, absorbed = self._aggregate(rec, p + "rho_e_u", r_ebar.unsqueeze(-2), absorbed)
        if r_out is not None:
            r_e, r_v = r_e.add_(r_out[0]), r_v.add_(r_out[1])
        # V' = relu(φv([V, ρin(E'), ρout(E')]))
        hidden = block.phi_e.out_features
        r_cat, absorbed = self._linear(rec, p + "phi_v", r_v, absorbed)
        r_nodes, r_in, r_outgoing = r_cat.split([block.phi_v.in_features - 2 * hidden, hidden, hidden], -1)
        r_in, absorbed = self._aggregate(rec, p + "rho_in", r_in, absorbed)
        r_outgoing, absorbed = self._aggregate(rec, p + "rho_out", r_outgoing, absorbed)
        # E' = relu(φe(E))
        r_edges, absorbed = self._linear(rec, p + "phi_e", r_e.add_(r_in).add_(r_outgoing), absorbed)
        return r_edges, r_nodes, absorbed

    def _mlp(self, policy: MLPPolicy, rec: Recorder, r_loc, absorbed):
        names = [n for n, m in policy.named_modules() if isinstance(m, nn.Linear)]
        r = torch.cat([r_loc, torch.zeros_like(r_loc)], -1)  # the log-std half is not explained
        for name in reversed(names):
            r, absorbed = self._linear(rec, name, r, absorbed)
        return [r], absorbed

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


class _Difference:
    """What a :class:`Recorder` holds, as differences from the reference's pass (``x − x̄``)."""

    def __init__(self, rec: Recorder, ref: Recorder):
        self.inputs = {k: v - ref.inputs[k] for k, v in rec.inputs.items()}
        self.outputs = {k: v - ref.outputs[k] for k, v in rec.outputs.items()}


def _real_inputs(policy: GNPolicy, graph: EntityGraph) -> dict[str, torch.Tensor]:
    """The structural zeros of a GN policy's layer inputs, as masks of the real inputs (where a
    spread bias share may go): the edge padding at block 1's φe (``edge_index = -1``), and at each
    φv the ``ρ_in``/``ρ_out`` columns of nodes without incoming/outgoing edges (means of nothing)."""
    masks = {"gn.block1.phi_e": torch.as_tensor(graph.edge_index >= 0)}
    for name in ("gn.block1", "gn.block2"):
        block: GNBlock = policy.get_submodule(name)
        hidden = block.phi_e.out_features
        node_in = block.phi_v.in_features - 2 * hidden
        has_in, has_out = (block.rho_in.count > 0).unsqueeze(-1), (block.rho_out.count > 0).unsqueeze(-1)
        nodes = has_in.new_ones(len(has_in), node_in)
        masks[name + ".phi_v"] = torch.cat([nodes, has_in.expand(-1, hidden), has_out.expand(-1, hidden)], -1)
    return masks


def _accumulate(absorbed, a):
    """Add a layer's absorbed relevance, summed over its entity axis if it has one."""
    if absorbed is None or a is None:
        return absorbed
    extra = tuple(range(absorbed.dim(), a.dim()))  # (an empty batch has no size to infer)
    return absorbed + (a.sum(extra) if extra else a)

"""Composites: which LRP rule each module type of a network gets (as zennit's composites).

=================================  =========================================================
module type                        rule
=================================  =========================================================
``nn.Linear``                      the LRP rule of the explanation (ε / αβ / z⁺,
                                   :mod:`lrprl.lrp.rules`), bias absorbed or spread
``MeanAggregation`` (GN ρ)         proportional: ``R_k = A_ik x_k / (y_i + ε) · R_i``
``nn.ReLU``, ``nn.LeakyReLU``,     pass: ``R_in = R_out`` (an elementwise activation keeps
``nn.Tanh``, ``nn.ELU``            its neuron's relevance; the next Linear's rule splits it)
``nn.Flatten``, ``nn.Unflatten``,  followed: a reshape, autograd routes the relevance
``nn.Identity``
=================================  =========================================================

Everything between modules (``cat``, ``split``, indexing, ``expand``) is followed through the
network's own graph (:mod:`lrprl.lrp.hooks`). A module with parameters of any other type (a
``LayerNorm``, a convolution) is refused in one line naming it and its type; a parameter-free
one is followed, and refused at the first pass if it computes anything but a routing of values.

To add a rule: a callable ``rule(ctx, name, call, module, x, y, R_y) -> R_x`` (``x`` the
module's input, ``y`` its output, ``R_y`` ``[*B, out]`` under the batched backward; ``ctx``:
the :class:`Context` of the pass), entered in a composite under the module type.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch
from torch import nn

from lrprl.lrp.rules import aggregation
from lrprl.nets.gn import MeanAggregation


@dataclass
class Context:
    """What the rules of one pass share: the Linear rule, and where the relevance is taken
    against a reference or spreads biases, the recorded inputs and outputs of those passes."""

    rule: object
    reference: object | None = None  # a Recorder of the reference's pass: x, z become x − x̄, z − z̄
    masks: dict = field(default_factory=dict)  # (name, call) → the layer's real inputs (bias="spread")

    def against_reference(self, name: str, call: int, x, y):
        if self.reference is None:
            return x, y
        return x - self.reference.inputs[name][call], y - self.reference.outputs[name][call]


def linear(ctx: Context, name, call, module: nn.Linear, x, y, relevance):
    """The explanation's rule on ``z = x Wᵀ + b`` (with a reference the bias cancels in ``z − z̄``)."""
    x, y = ctx.against_reference(name, call, x, y)
    bias = None if ctx.reference is not None else module.bias
    r, _ = ctx.rule.linear(
        x, module.weight, bias, relevance, z=y, track=False, mask=ctx.masks.get((name, call))
    )
    return r


def mean_aggregation(ctx: Context, name, call, module: MeanAggregation, x, y, relevance):
    """The proportional rule of a mean over the entity axis (:func:`lrprl.lrp.rules.aggregation`)."""
    x, y = ctx.against_reference(name, call, x, y)
    bias = getattr(ctx.rule, "bias", "absorb")
    epsilon = getattr(ctx.rule, "epsilon", 1e-9)
    r, _ = aggregation(module, x, relevance, epsilon, y=y, track=False, inplace=True, bias=bias)
    return r


def passes(ctx, name, call, module, x, y, relevance):
    """``R_in = R_out`` (the replay skips the module altogether: :class:`~lrprl.lrp.hooks.Replayed`)."""
    return relevance


DEFAULT = {
    nn.Linear: linear,
    MeanAggregation: mean_aggregation,
    nn.ReLU: passes,
    nn.LeakyReLU: passes,
    nn.Tanh: passes,
    nn.ELU: passes,
}
FOLLOWED = (nn.Flatten, nn.Unflatten, nn.Identity)


def rules_of(network: nn.Module, composite: dict = DEFAULT) -> dict[str, object]:
    """``{module name: rule}`` for every module of ``network`` the composite has a rule for; a
    ``TypeError`` naming the first module with parameters it has none for."""
    found = {}
    for name, module in network.named_modules():
        rule = next((r for kind, r in composite.items() if type(module) is kind), None)
        if rule is None:
            rule = next((r for kind, r in composite.items() if isinstance(module, kind)), None)
        if rule is not None:
            found[name] = rule
        elif not list(module.children()) and not isinstance(module, FOLLOWED):
            if any(True for _ in module.parameters(recurse=False)):
                known = ", ".join(k.__name__ for k in composite)
                raise TypeError(
                    f"no LRP rule for module {name or '<root>'!r} of type {type(module).__name__} "
                    f"(rules for: {known})"
                )
    return found


def structural_zero_masks(network: nn.Module, linears: list[str], live_inputs: list[torch.Tensor]):
    """``{(name, call): mask}`` of each Linear's real inputs: a forward pass on indicators (1 where
    an input is real, 0 at padding) in which every Linear's output row is 1 where any of its
    inputs is live; means over nothing stay 0 (module docstring of :mod:`lrprl.lrp.rules`)."""
    from lrprl.lrp.hooks import Recorder

    def live_rows(module, x, output):
        return (x != 0).any(-1, keepdim=True).to(output.dtype).expand_as(output)

    modules = {name: network.get_submodule(name) for name in linears}
    with torch.no_grad(), Recorder(modules, replace=live_rows) as rec:
        network(*live_inputs)
    return {(name, call): (x != 0) for name, xs in rec.inputs.items() for call, x in enumerate(xs)}

"""The hook core: attach a rule to every module of a network for one forward pass.

Relevance travels backwards as autograd's gradient does: :class:`Hooked` registers, on each
module the composite gives a rule (:mod:`lrprl.lrp.composites`), a forward hook that replaces the
module's output by the same values from :class:`RuleFunction`, whose backward is the rule
``R_out → R_in`` instead of the module's Jacobian. Between those modules relevance flows through
the network's own operations — ``cat``, ``split``, indexing, ``expand``, reshapes — whose
gradients route values without changing them, which is the right routing for relevance (a copy's
relevance is the sum of its copies', a gathered item's the sum of its uses'). Operations that
would *transform* a gradient (a ``sum``, a product, an activation without a rule) are refused by
:func:`check_routing` before their numbers could be taken for relevance.

The batch of explained action elements rides on autograd's batched gradients
(``is_grads_batched``: one backward pass for all h actions, vmapped), so each rule runs once per
layer however many actions are explained. The module's own forward runs with gradients off (its
graph would be discarded), and hooks are removed on exit: the network is left exactly as it was.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import nn


class RuleFunction(torch.autograd.Function):
    """``y`` (the module's output) in forward; ``backward(R_y) = rule(R_y)``, a closure over the
    module's recorded input and output."""

    @staticmethod
    def forward(ctx, x, y, backward):
        ctx.rule = backward
        return y.clone()

    @staticmethod
    def backward(ctx, relevance):
        return ctx.rule(relevance), None, None


class Hooked:
    """``with Hooked(network, attach): network(x)`` — for every module ``m`` for which
    ``attach(name, m)`` returns a callable ``f``, the output becomes
    ``RuleFunction(x, y, lambda R: f(call, x, y, R))`` with ``call`` the index of this call of
    ``m`` in the pass (a module called twice gets a rule per call). ``attach`` returning None
    leaves a module alone."""

    def __init__(self, network: nn.Module, attach: Callable):
        self.network, self.attach = network, attach
        self._handles, self._grad = [], []
        self.calls: dict[str, int] = {}

    def __enter__(self) -> Hooked:
        for name, module in self.network.named_modules():
            rule = self.attach(name, module)
            if rule is not None:
                self._handles.append(module.register_forward_pre_hook(self._before))
                self._handles.append(module.register_forward_hook(self._after(name, rule)))
        return self

    def _before(self, module, args):
        self._grad.append(torch.is_grad_enabled())
        torch.set_grad_enabled(False)

    def _after(self, name: str, rule: Callable):
        def hook(module, args, output):
            torch.set_grad_enabled(self._grad.pop())
            call = self.calls.get(name, 0)
            self.calls[name] = call + 1
            x, y = args[0], output.detach()
            if not x.requires_grad:
                return output
            return RuleFunction.apply(x, y, lambda r: rule(call, x.detach(), y, r))

        return hook

    def __exit__(self, *exc):
        for handle in self._handles:
            handle.remove()
        self._handles.clear()


class Recorder:
    """``with Recorder(network, names): network(x)`` keeps each named module's input and output
    per call, ``(inputs[name][call], outputs[name][call])`` (the reference's pass; the
    structural-zero masks' pass)."""

    def __init__(self, network: nn.Module, names, replace: Callable | None = None):
        self.network, self.names, self.replace = network, set(names), replace
        self.inputs: dict[str, list[torch.Tensor]] = {}
        self.outputs: dict[str, list[torch.Tensor]] = {}
        self._handles = []

    def __enter__(self) -> Recorder:
        for name, module in self.network.named_modules():
            if name in self.names:
                self._handles.append(module.register_forward_hook(self._hook(name)))
        return self

    def _hook(self, name):
        def store(module, args, output):
            output = output if self.replace is None else self.replace(module, args[0], output)
            self.inputs.setdefault(name, []).append(args[0].detach())
            self.outputs.setdefault(name, []).append(output.detach())
            return output

        return store

    def __exit__(self, *exc):
        for handle in self._handles:
            handle.remove()
        self._handles.clear()


# autograd operations that route values unchanged (their gradient is the right routing of relevance)
ROUTING = {
    "AccumulateGrad", "AliasBackward", "CatBackward", "CloneBackward", "ExpandBackward",
    "GatherBackward", "IndexBackward", "IndexSelectBackward", "NarrowBackward", "PermuteBackward",
    "RuleFunctionBackward", "SelectBackward", "SliceBackward", "SplitBackward",
    "SplitWithSizesBackward", "SqueezeBackward", "StackBackward", "TBackward", "ToCopyBackward",
    "TransposeBackward", "UnbindBackward", "UnsafeViewBackward", "UnsqueezeBackward",
    "ViewBackward", "ReshapeAliasBackward",
}  # fmt: skip


def check_routing(output: torch.Tensor, network: nn.Module) -> None:
    """A ``TypeError`` naming the first operation between the inputs and ``output`` that is
    neither a module with a rule nor a routing of values (module docstring)."""
    seen, todo = set(), [output.grad_fn]
    while todo:
        fn = todo.pop()
        if fn is None or fn in seen:
            continue
        seen.add(fn)
        kind = type(fn).__name__.rstrip("0123456789")
        if kind not in ROUTING:
            raise TypeError(
                f"cannot explain {type(network).__name__}: its output depends on {kind.removesuffix('Backward')} "
                "outside any module with an LRP rule (a functional op in forward); make it a module "
                "the composite has a rule for (lrprl.lrp.composites)"
            )
        todo.extend(f for f, _ in fn.next_functions)

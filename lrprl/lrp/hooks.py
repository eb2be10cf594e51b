"""The hook core: record what every module with a rule saw, then replay the network with the
rules in the modules' place, so that relevance travels backwards as autograd's gradient does.

1. :class:`Recorder` runs the network once on the states (hooks keep each ruled module's input
   ``x`` and output ``z`` per call; hooks removed on exit).
2. :class:`Replayed` runs the network's own forward again on the inputs copied along a leading
   axis of the h explained actions — stride-0 views, no arithmetic — with each ruled module's
   ``forward`` replaced by :class:`RuleFunction`: its output is the recorded ``z`` (broadcast to
   the action axis), its backward the rule ``R_out [h, *B, out] → R_in`` on the recorded ``x``,
   ``z`` (:mod:`lrprl.lrp.composites`). Between those modules relevance flows through the
   network's own operations — ``cat``, ``split``, indexing, ``expand``, reshapes — whose
   gradients route values without changing them, which is the right routing for relevance (a
   copy's relevance is the sum of its copies', a gathered item's the sum of its uses'), and the
   h actions are a batch dimension of one ordinary backward pass.

Operations that would *transform* a gradient (a ``sum``, a product, an activation without a rule)
are refused by :func:`check_routing` before their numbers could be taken for relevance. A module
called twice gets its own recorded ``x``, ``z`` and rule per call. The network is left exactly as
it was.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import nn


class RuleFunction(torch.autograd.Function):
    """``z`` (the recorded output) in forward; ``backward(R_z) = rule(R_z)``."""

    @staticmethod
    def forward(ctx, x, z, backward):
        ctx.rule, ctx.shape = backward, x.shape
        return z

    @staticmethod
    def backward(ctx, relevance):
        return ctx.rule(relevance).reshape(ctx.shape), None, None


class Replayed:
    """``with Replayed(modules, rules, recorded, h): network(*inputs_h)`` — each of ``modules``
    (``{name: module}``) named in ``rules`` returns its recorded output broadcast to ``[h, …]``
    and, backwards, applies ``rules[name](call, x, z, R)`` with the ``x``, ``z`` of that call (a
    :class:`Recorder`); a module whose rule is ``None`` passes relevance unchanged: in the
    replay it returns its input (an elementwise activation; the next rule reads recorded values)."""

    def __init__(self, modules: dict[str, nn.Module], rules: dict, recorded: Recorder, h: int):
        self.modules, self.rules, self.recorded, self.h = modules, rules, recorded, h
        self.calls: dict[str, int] = {}
        self.chunk = slice(None)
        self._patched: list[nn.Module] = []

    def select(self, chunk: slice) -> slice:
        """Replay the states ``chunk`` of the recording next (the calls counted afresh)."""
        self.chunk, self.calls = chunk, {}
        return chunk

    def __enter__(self) -> Replayed:
        for name, rule in self.rules.items():
            module = self.modules[name]
            module.forward = _identity if rule is None else self._forward(name)
            self._patched.append(module)
        return self

    def _forward(self, name: str):
        rule = self.rules[name]

        def forward(x, *rest):
            call = self.calls.get(name, 0)
            self.calls[name] = call + 1
            x0 = self.recorded.inputs[name][call][self.chunk]
            z0 = self.recorded.outputs[name][call][self.chunk]
            z = z0.expand(self.h, *z0.shape)
            return RuleFunction.apply(x, z, lambda r: rule(call, x0, z0, r))

        return forward

    def __exit__(self, *exc):
        for module in self._patched:
            del module.forward
        self._patched.clear()


def _identity(x, *rest):
    return x


class Recorder:
    """``with Recorder(modules): network(x)`` keeps the input and output of each of ``modules``
    (``{name: module}``) per call, ``(inputs[name][call], outputs[name][call])``; ``replace``
    may substitute an output (the structural-zero masks' pass)."""

    def __init__(self, modules: dict[str, nn.Module], replace: Callable | None = None):
        self.modules, self.replace = modules, replace
        self.inputs: dict[str, list[torch.Tensor]] = {}
        self.outputs: dict[str, list[torch.Tensor]] = {}
        self._handles = []

    def __enter__(self) -> Recorder:
        for name, module in self.modules.items():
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

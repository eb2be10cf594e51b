"""The hook core: record what every layer of a policy saw in one forward pass.

``Recorder(module)`` is a context manager; on entry it registers a forward hook on each
submodule that LRP needs (``nn.Linear`` and :class:`~lrprl.nets.gn.MeanAggregation`), on exit
it removes them, leaving the module exactly as it was. Each hook stores the layer's input and
output (the pre-activation ``z``, since ReLUs are modules of their own) — a
module called twice would overwrite it, so a second call is an error (the pitfall of
hook-based LRP libraries, docs/explanation.md).
"""

from __future__ import annotations

import torch
from torch import nn

from lrprl.nets.gn import MeanAggregation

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

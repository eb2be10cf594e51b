"""Networks over a member axis: G copies of one ``nn.Module`` whose parameters are stacked along
a leading dim, applied to inputs ``[G, B, …]`` in one call.

* :func:`stack_parameters` stacks K modules (or K pairs of twins, ``[K, 2, …]``) into one
  ``TensorDictParams``: trained parameters stay ``nn.Parameter``, buffers (the GN's aggregation
  constants) stay buffers.
* :class:`MemberAxisNet` calls the module on stacked parameters: a TorchRL ``MLP``
  (``Linear``/``ReLU`` alternating) as one ``baddbmm`` per layer, ``h ← ReLU(h Wᵀ + b)`` (no ReLU
  after the last); any other module (the GN) through ``torch.vmap`` of
  ``torch.func.functional_call`` (G = 1, a lone run's policy: the ``functional_call`` alone,
  vmap's wrapping costs more than the small GN's arithmetic). All are the module's own
  arithmetic, member by member.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictParams
from torch import nn
from torch.func import functional_call


def stack_parameters(
    nets: Sequence[nn.Module] | Sequence[Sequence[nn.Module]], trainable=True
) -> TensorDictParams:
    """The parameters and buffers of ``nets`` stacked ``[K, …]`` (or ``[K, 2, …]`` for K pairs),
    copied: training the stack leaves the modules as they were. ``trainable=False``: every
    tensor a buffer (target networks)."""

    def stack(modules):
        return torch.stack([TensorDict.from_module(m).data for m in modules])

    nested = isinstance(nets[0], Sequence)
    td = torch.stack([stack(pair) for pair in nets]) if nested else stack(nets)
    td = td.clone()
    first = nets[0][0] if nested else nets[0]
    for name, _ in first.named_parameters() if trainable else ():
        key = tuple(name.split("."))
        td.set(key, nn.Parameter(td.get(key)))
    return TensorDictParams(td, no_convert=True)


def autocast(device: torch.device, precision: str):
    """``precision="bf16"``: the networks' matmuls in bfloat16 (torch autocast; weights, optimiser
    state and the loss arithmetic stay float32); ``"fp32"``: nothing changes."""
    return torch.autocast(device.type, dtype=torch.bfloat16, enabled=precision == "bf16")


class MemberAxisNet:
    """``module`` applied with G sets of parameters at once (module docstring)."""

    def __init__(self, module: nn.Module):
        self.module = module
        self.keys = list(TensorDict.from_module(module).keys(True, True))
        self.names = [".".join(k) for k in self.keys]
        self.layers = _linear_layers(module, self.names)

    def tensors(self, params: TensorDictBase, groups: int = 1) -> list[torch.Tensor]:
        """``params``' tensors in the module's order, their leading ``groups + 1`` dims flattened
        into one (``[K, 2, …]`` → ``[2K, …]`` for twins)."""
        return [params.get(k).flatten(0, groups - 1) if groups > 1 else params.get(k) for k in self.keys]

    @property
    def is_mlp(self) -> bool:
        return bool(self.layers)

    def mlp(self, tensors: list[torch.Tensor], x: torch.Tensor) -> torch.Tensor:
        """The module's MLP on ``x`` ``[G, B, in]``, one ``baddbmm`` per layer."""
        for n, (w, b) in enumerate(self.layers):
            x = torch.baddbmm(tensors[b].unsqueeze(1), x, tensors[w].transpose(1, 2))
            if n < len(self.layers) - 1:
                x = x.relu_()  # (in place: baddbmm's gradient needs its inputs, not its output)
        return x

    def vmap(self, tensors: list[torch.Tensor], *inputs: torch.Tensor, part: str = ""):
        """``module(*inputs)`` for each of the G parameter sets (inputs ``[G, B, …]``); with
        ``part``, the submodule of that name instead (``"gn"``: the Q net's graph network)."""
        module, prefix = (getattr(self.module, part), f"{part}.") if part else (self.module, "")
        mine = [(n.removeprefix(prefix), t) for n, t in zip(self.names, tensors) if n.startswith(prefix)]

        def one(params, *x):
            return functional_call(module, dict(zip([n for n, _ in mine], params)), x)

        if inputs[0].shape[0] == 1:  # one set: the call itself (module docstring)
            out = one([t[0] for _, t in mine], *(x[0] for x in inputs))
            return tuple(o.unsqueeze(0) for o in out) if isinstance(out, tuple) else out.unsqueeze(0)
        return torch.vmap(one)([t for _, t in mine], *inputs)


def _linear_layers(module: nn.Module, names: list[str]) -> list[tuple[int, int]]:
    """For a module whose ``mlp`` is a TorchRL ``MLP`` (``Linear`` and ``ReLU`` alternating, the
    MLP policy and Q net): each ``Linear``'s (weight, bias) positions in ``names``; ``[]``
    otherwise (the GN: the vmap path)."""
    from lrprl.nets.builders import MLPPolicy, MLPQValue

    if not isinstance(module, (MLPPolicy, MLPQValue)):
        return []
    layers = [i for i, m in enumerate(module.mlp) if isinstance(m, nn.Linear)]
    relus = [i for i, m in enumerate(module.mlp) if isinstance(m, nn.ReLU)]
    if len(module.mlp) != 2 * len(layers) - 1 or relus != [i + 1 for i in layers[:-1]]:
        return []
    return [(names.index(f"mlp.{i}.weight"), names.index(f"mlp.{i}.bias")) for i in layers]

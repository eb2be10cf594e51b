"""LRP rules (Bach et al. 2015; Montavon et al. 2019) for the layers of our policies.

Every rule maps the relevance of a layer's outputs to its inputs. Relevance tensors carry a
leading *action* axis: ``R`` has shape ``[h, *B, out]`` for an input ``x`` of shape ``[*B, in]``,
so all h explained action elements travel through one pass.

Linear ``z_j = Σ_i x_i w_ij + b_j``, with ``z_ij = x_i w_ij``:

* ε-rule:  ``R_i = Σ_j z_ij / (z_j + ε·sign(z_j)) · R_j``  (ε → 0 is LRP-0, the authors' choice)
* αβ-rule: ``R_i = Σ_j (α z_ij⁺ / z_j⁺ − β z_ij⁻ / z_j⁻) · R_j``, α − β = 1, ``z_j^± = Σ_i z_ij^± + b_j^±``
* z⁺-rule: αβ with α = 1, β = 0.

Bias shares: the bias ``b_j`` is an input of neuron j and takes the share ``b_j · s_j`` of its
relevance (``s_j = R_j / z_j``, ε included). ``bias="absorb"`` (default, as zennit and captum)
drops that share, so ``Σ_i R_i = Σ_j R_j − absorbed``; ``bias="spread"`` hands it in equal parts
to the layer's real inputs — every input but the structural zeros named by ``mask`` (the graph's
padding, an aggregate over no edges), whatever its value — so relevance is conserved exactly.
Every rule returns ``(R_in, absorbed)`` with ``absorbed`` of shape ``[h, *B]``.

Mean aggregation ``y_i = Σ_k A_ik x_k`` (no bias, ``A ≥ 0`` fixed): proportional to each source's
contribution, ``R_k = Σ_i A_ik x_k / (y_i + ε·sign(y_i)) · R_i`` — the ε-rule of a fixed linear map,
applied per feature along the entity axis, for every rule (the authors divide by the sum). With
``bias="spread"`` the stabiliser's share goes to the sources by their weights,
``R_k = Σ_i A_ik (x_k + ε·sign(y_i)) / (y_i + ε·sign(y_i)) · R_i``, so a mean of zeros passes its
relevance on in equal parts instead of absorbing it.

ReLU passes relevance unchanged; ``cat`` splits it; the index that built the graph scatters it back.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

BIAS_MODES = ("absorb", "spread")


def _stabilise(z: torch.Tensor, eps: float) -> torch.Tensor:
    """``z + ε·sign(z)`` with ``sign(0) = +1``."""
    return torch.where(z >= 0, z + eps, z - eps) if eps else z


def _divide(r: torch.Tensor, d: torch.Tensor, eps: float, inplace: bool = False) -> torch.Tensor:
    """``r / d``; for ``ε = 0`` with ``0`` where ``d = 0`` (a dead neuron or an empty aggregate
    passes nothing). For ``ε > 0`` the stabilised ``d`` is never 0. ``inplace`` overwrites ``r``
    (the engine's own intermediate relevances: no new action-wide buffer)."""
    if eps > 0:
        inv = d.reciprocal()  # computed once, not per action
        return r.mul_(inv) if inplace else r * inv
    return torch.where(d == 0, torch.zeros((), dtype=r.dtype), r / torch.where(d == 0, torch.ones_like(d), d))


def _spread(x: torch.Tensor, r_in: torch.Tensor, share: torch.Tensor, bias: str, mask=None):
    """Apply the bias policy; ``share`` ``[h, *B, ...]`` is the bias relevance of each output row.

    ``spread`` splits it equally among the row's real inputs: all of them, or those where the
    boolean ``mask`` (broadcast against ``x``) is true; a row without real inputs keeps it absorbed.
    """
    if bias != "spread":
        return r_in, share
    if mask is None:
        return r_in + (share / x.shape[-1]).unsqueeze(-1), torch.zeros_like(share)
    live = mask.to(x.dtype).expand_as(x)
    count = live.sum(-1)
    r_in = r_in + (share / count.clamp(min=1)).unsqueeze(-1) * live
    return r_in, torch.where(count > 0, torch.zeros_like(share), share)


@dataclass(frozen=True)
class Epsilon:
    """The ε-rule. ``epsilon=1e-9`` is numerically LRP-0 (the authors used ≈1e-16)."""

    epsilon: float = 1e-9
    bias: str = "absorb"

    def linear(
        self, x, weight, bias, relevance, z=None, track: bool = True, inplace: bool = False, mask=None
    ):
        """``(R_in, absorbed)``; ``z`` (the layer's output) is recomputed if not given; with
        ``track=False`` and absorbed biases the bias shares are not computed (returns None);
        ``inplace`` may overwrite ``relevance``; ``mask``: the real inputs (``bias="spread"``)."""
        z = torch.nn.functional.linear(x, weight, bias) if z is None else z
        d = _stabilise(z, self.epsilon)
        s = _divide(relevance, d, self.epsilon, inplace)
        r_in = (s @ weight).mul_(x)
        if not track and self.bias == "absorb":
            return r_in, None
        share = s * (d - z)  # ε sign(z_j) s_j
        if bias is not None:
            share = share + s * bias
        return _spread(x, r_in, share.sum(-1), self.bias, mask)


@dataclass(frozen=True)
class AlphaBeta:
    """The αβ-rule (α − β = 1); ``AlphaBeta(1, 0)`` is the z⁺-rule."""

    alpha: float = 2.0
    beta: float = 1.0
    bias: str = "absorb"
    epsilon: float = 1e-9  # only guards empty denominators

    def __post_init__(self):
        if abs(self.alpha - self.beta - 1.0) > 1e-9:
            raise ValueError(f"αβ-rule needs alpha - beta = 1 (got alpha={self.alpha}, beta={self.beta})")

    def linear(
        self, x, weight, bias, relevance, z=None, track: bool = True, inplace: bool = False, mask=None
    ):
        xp, xn = x.clamp(min=0), x.clamp(max=0)
        wp, wn = weight.clamp(min=0), weight.clamp(max=0)
        b = torch.zeros(weight.shape[0], dtype=x.dtype, device=x.device) if bias is None else bias
        F = torch.nn.functional.linear
        zp = F(xp, wp) + F(xn, wn)  # Σ_i z_ij⁺
        zn = F(xp, wn) + F(xn, wp)  # Σ_i z_ij⁻
        sp = _divide(relevance, zp + b.clamp(min=0) + self.epsilon, self.epsilon)
        r_in = self.alpha * (xp * (sp @ wp) + xn * (sp @ wn))
        share = self.alpha * sp * b.clamp(min=0)
        if self.beta:
            sn = _divide(relevance, zn + b.clamp(max=0) - self.epsilon, self.epsilon)
            r_in = r_in - self.beta * (xp * (sn @ wn) + xn * (sn @ wp))
            share = share - self.beta * sn * b.clamp(max=0)
        return _spread(x, r_in, share.sum(-1), self.bias, mask)


def ZPlus(bias: str = "absorb") -> AlphaBeta:  # a rule, named as in the literature
    """The z⁺-rule: only positive contributions, ``R_i = Σ_j z_ij⁺ / z_j⁺ · R_j``."""
    return AlphaBeta(1.0, 0.0, bias=bias)


def aggregation(
    agg,
    x,
    relevance,
    epsilon: float = 1e-9,
    y=None,
    track: bool = True,
    inplace: bool = False,
    bias: str = "absorb",
):
    """Mean aggregation ``y = A x`` over the entity axis: ``x [*B, K, F]``, ``R [h, *B, I, F]``.

    ``R_k = A[seg_k, k] x_k · R_seg_k / (y_seg_k + ε·sign)``: each item has one segment, so the
    sum over ``i`` is a gather (``agg`` is a :class:`~lrprl.nets.gn.MeanAggregation`). With
    ``bias="spread"`` ``x_k`` becomes ``x_k + ε·sign(y_seg_k)`` (module docstring: conserved).
    Returns ``(R_x [h, *B, K, F], absorbed [h, *B] or None)``; only the ε stabiliser is absorbed.
    """
    y = torch.matmul(agg.weight.to(x.dtype), x) if y is None else y
    d = _stabilise(y, epsilon)
    spread = bias == "spread"
    if spread:
        eps_part = d - y  # [*B, I, F], before ``s`` may overwrite anything
    s = _divide(relevance, d, epsilon, inplace)
    share = agg.share.to(x.dtype).unsqueeze(-1)
    if s.shape[-2] == 1:  # a global mean: broadcast instead of gathering
        source = x + eps_part if spread else x
        r_in = s * (source * share)
    else:
        source = x + eps_part.index_select(-2, agg.segment) if spread else x
        r_in = s.index_select(-2, agg.segment).mul_(source * share)  # A[seg_k, k] x_k, not action-wide
    if not track:
        return r_in, None
    if spread:  # an empty segment (no items) has nowhere to send its relevance
        empty = (agg.count == 0).to(x.dtype).unsqueeze(-1)
        return r_in, (s * d * empty).sum((-1, -2))  # R_i = s_i d_i
    return r_in, (s * (d - y)).sum((-1, -2))


def make_rule(name: str, epsilon: float = 1e-9, alpha: float = 2.0, beta: float = 1.0, bias: str = "absorb"):
    """A rule by name: ``epsilon`` | ``alphabeta`` | ``zplus``."""
    if bias not in BIAS_MODES:
        raise ValueError(f"unknown bias mode {bias!r}; valid: {', '.join(BIAS_MODES)}")
    if name == "epsilon":
        return Epsilon(epsilon, bias)
    if name == "alphabeta":
        return AlphaBeta(alpha, beta, bias, epsilon)
    if name == "zplus":
        return ZPlus(bias)
    raise ValueError(f"unknown LRP rule {name!r}; valid: epsilon, alphabeta, zplus")

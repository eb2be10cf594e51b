"""One member's slice of the stacked SAC state, and back: what a member's checkpoint holds of
the ensemble it trained in, and what an evaluation or an explanation sees of its policy.

Every tensor of :class:`~lrprl.sac.loss.StackedSACLoss`'s ``state_dict`` has the member on its
first dim (the policy ``[K, …]``, the critics and targets ``[K, 2, …]``, ``log α`` ``[K]``), and
so has every Adam moment of it; Adam's step counter is shared (members move in lockstep).
"""

from __future__ import annotations

import torch
from tensordict import TensorDict


def member_state(loss, optimizer: torch.optim.Optimizer, k: int) -> dict:
    """Member ``k``'s networks, temperature and Adam moments: ``{"sac": …, "optimizer": …}``."""
    sac = {key: t[k].clone() for key, t in loss.state_dict().items()}
    moments = {
        i: {
            "step": s["step"].clone(),
            "exp_avg": s["exp_avg"][k].clone(),
            "exp_avg_sq": s["exp_avg_sq"][k].clone(),
        }
        for i, s in optimizer.state_dict()["state"].items()
    }
    return {"sac": sac, "optimizer": moments}


@torch.no_grad()
def load_member_sac(loss, k: int, sac: dict) -> None:
    """Write a member's saved networks and temperature (:func:`member_state`'s ``"sac"``) into
    slot ``k`` of the stack."""
    own = loss.state_dict(keep_vars=True)
    # an empty buffer the networks no longer have (the GN's unused identity of a pre-release 0.3)
    sac = {k: v for k, v in sac.items() if k in own or v.numel()}
    if own.keys() != sac.keys():
        missing = sorted(set(own) ^ set(sac))[:3]
        raise ValueError(f"the saved SAC state does not fit these networks (keys {missing} differ)")
    for key, t in own.items():
        t.data[k].copy_(sac[key])


def load_moments(optimizer: torch.optim.Optimizer, moments: list[dict]) -> None:
    """Stack the members' saved Adam moments into ``optimizer`` (all empty: a fresh Adam)."""
    if not any(moments):
        return
    if not all(moments):
        raise RuntimeError("ensemble members' optimisers are at different steps (some have none)")
    stacked = {}
    for i, first in moments[0].items():
        if any(not torch.equal(m[i]["step"], first["step"]) for m in moments):
            raise RuntimeError("ensemble members' optimisers are at different steps")
        stacked[i] = {"step": first["step"].clone()}
        for key in ("exp_avg", "exp_avg_sq"):
            stacked[i][key] = torch.stack([m[i][key] for m in moments]).to(first[key].device)
    optimizer.load_state_dict({"state": stacked, "param_groups": optimizer.state_dict()["param_groups"]})


@torch.no_grad()
def export_policy(loss, k: int, policy: torch.nn.Module) -> None:
    """Member ``k``'s policy parameters into ``policy`` (its lone network, for collection-free
    use: evaluation, explanation, the checkpoint's ``actor``)."""
    TensorDict.from_module(policy).update_(loss.actor_network_params[k].data)


def critic_state(sac: dict) -> dict:
    """The twin critics' own state dicts ``{"q1": …, "q2": …}`` from a member's ``"sac"`` slice
    (:func:`member_state`: the critics' tensors ``[2, …]``, twin i at i)."""
    prefix = "qvalue_network_params."
    own = {k.removeprefix(prefix): t for k, t in sac.items() if k.startswith(prefix)}
    return {f"q{i + 1}": {k: t[i].clone() for k, t in own.items()} for i in range(2)}

"""The SAC loss of K independent agents at once, along a leading member axis.

TorchRL ``SACLoss``'s (v2: twin Q, no value net, automatic temperature), term for term, for
member k on its own batch ``(s, a, r, s', terminated)`` and its own draws ε', ε::

    a' = tanh(μ(s') + σ(s') ε'),   ã = tanh(μ(s) + σ(s) ε),     ε', ε ~ N(0, I)
    y     = r + γ (1 − terminated) min_i (Q̄_i(s', a') − α log π(a'|s'))   (TD(0), no gradient)
    J_Q   = mean_b Σ_i (Q_i(s, a) − y)²
    J_π   = mean_b (α log π(ã|s) − min_i Q_i(s, ã))                         (Q detached)
    J_α   = mean_b (−log α · (log π(ã|s) + H̄)),    α = exp(log α) detached elsewhere
    θ̄ ← θ̄ + τ (θ − θ̄)                                   (TorchRL ``SoftUpdate`` on this loss)

The draws are inputs (``noise`` and ``("next", "noise")``), not taken inside the loss: each
member draws them from its own generator, so a seed trains the same in an ensemble of any size
(``SACLoss`` under ``vmap`` would draw every member's ε from one shared stream). With the same
batch and draws the losses and gradients are ``SACLoss``'s (tested against it).

Members share no data and no gradients (their parameters are disjoint, so ∂(Σ_k J_k)/∂θ_k =
∂J_k/∂θ_k and one Adam over the stacked tensors is K Adams); they share arithmetic.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from tensordict import NestedKey, TensorDict, TensorDictBase
from torch import nn
from torchrl.modules.distributions.continuous import SafeTanhTransform
from torchrl.objectives import LossModule
from torchrl.objectives.utils import ValueEstimators
from torchrl.objectives.value.functional import td0_return_estimate

from lrprl.nets.builders import GaussianHead
from lrprl.sac.member_axis import MemberAxisNet, autocast, stack_parameters

LOSSES = ("loss_actor", "loss_qvalue", "loss_alpha")
METRICS = (*LOSSES, "alpha", "entropy")


def batch_keys(obs_keys, action="action", reward="reward", terminated="terminated") -> list:
    """The keys SAC reads of a transition: the observation keys, the same under ``"next"``, the
    action, and ``reward`` and ``terminated`` under ``"next"``."""
    obs = [(k,) if isinstance(k, str) else tuple(k) for k in obs_keys]
    return [*obs, *[("next", *k) for k in obs], action, ("next", reward), ("next", terminated)]


class StackedSACLoss(LossModule):
    """SAC for K agents: the policies' parameters ``[K, …]``, the twin critics' and their targets'
    ``[K, 2, …]``, ``log α`` ``[K]``. Input: a TensorDict of batch ``[K, B]`` with the
    observation keys (and under ``"next"``), ``action``, ``("next", "reward")``,
    ``("next", "terminated")``, ``noise`` and ``("next", "noise")``. Output: :data:`METRICS`,
    each ``[K]``.

    ``policies[k]`` maps the observation tensors to ``(μ, σ)``; ``qvalues[k]`` is a pair of Q
    nets mapping them and the action to ``Q``. Their current values seed the stack.
    """

    @dataclass
    class _AcceptedKeys:
        action: NestedKey = "action"
        reward: NestedKey = "reward"
        terminated: NestedKey = "terminated"
        noise: NestedKey = "noise"

    default_value_estimator = ValueEstimators.TD0
    out_keys = list(METRICS)

    def __init__(
        self,
        policies,
        qvalues,
        obs_keys,
        *,
        q_keys=None,
        alpha_init=1.0,
        target_entropy=None,
        precision="fp32",
    ):
        super().__init__()
        self.obs_keys = _nested(obs_keys)  # the policy's inputs
        self.q_keys = (
            self.obs_keys if q_keys is None else _nested(q_keys)
        )  # the critic's (a GN actor's MLP critic)
        self.actor = MemberAxisNet(policies[0])
        self.qvalue = MemberAxisNet(qvalues[0][0])
        self.actor_network_params = stack_parameters(policies)
        self.qvalue_network_params = stack_parameters(qvalues)
        self.target_qvalue_network_params = stack_parameters(qvalues, trainable=False)
        # pinned: torchrl 0.15.0 — a LossModule lists in ``_has_update_associated`` the target
        # networks a SoftUpdate must track (SACLoss sets the same entry; tests/test_pins.py)
        self._has_update_associated = {"qvalue_network": False}
        k = len(policies)
        self.log_alpha = nn.Parameter(torch.full((k,), math.log(alpha_init)))
        self.target_entropy = float(target_entropy)
        self.precision = precision
        self.tanh = SafeTanhTransform()  # TanhNormal's own transform (actions in [−1, 1])
        self.make_value_estimator()

    @property
    def size(self) -> int:
        return self.log_alpha.shape[0]

    @property
    def batch_keys(self) -> list:
        """What the loss reads of a transition (:func:`batch_keys`; a replay buffer keeps these)."""
        t = self.tensor_keys
        return batch_keys(list(dict.fromkeys(self.obs_keys + self.q_keys)), t.action, t.reward, t.terminated)

    @property
    def in_keys(self) -> list:
        """:attr:`batch_keys` and the member's draws ε (``noise``) and ε' (``("next", "noise")``)."""
        return [*self.batch_keys, self.tensor_keys.noise, ("next", self.tensor_keys.noise)]

    def make_value_estimator(self, value_type: ValueEstimators = None, **hyperparams):
        """TD(0) (SAC's target), ``gamma`` 0.99 unless given; other estimators are not offered."""
        if value_type not in (None, ValueEstimators.TD0):
            raise NotImplementedError(f"{type(self).__name__} implements TD(0) only, not {value_type}")
        self.value_type, self.gamma = ValueEstimators.TD0, hyperparams.get("gamma", 0.99)
        return self

    # -- the networks over the member axis ----------------------------------------------------
    def policy(self, params, obs: list[torch.Tensor]):
        """``(μ, σ)`` of every member, obs ``[K, B, …]``."""
        net = self.actor
        with autocast(obs[0].device, self.precision):
            tensors = net.tensors(params)
            if net.is_mlp:
                return GaussianHead()(*net.mlp(tensors, obs[0]).float().chunk(2, -1))
            loc, scale = net.vmap(tensors, *obs)
        return loc.float(), scale.float()

    def twin_q(self, params, obs: list[torch.Tensor], action: torch.Tensor, features=None) -> torch.Tensor:
        """``Q_i(s, a)`` of both twins of every member: ``[K, 2, B]`` (the 2K nets as one group).

        ``Q(s, a) = head([f(s), a])`` with ``f`` the identity (MLP) or the GN's 64-d global (GN):
        ``features``, the twins' ``f(s)`` of an earlier call on the same states, skips ``f``
        (:meth:`q_features`)."""
        net, (k, b) = self.qvalue, action.shape[:2]
        features = self.q_features(params, obs) if features is None else features
        with autocast(action.device, self.precision):
            tensors = net.tensors(params, groups=2)
            x = torch.cat([features, _twice(action)], -1)
            q = net.mlp(tensors, x) if net.is_mlp else net.vmap(tensors, x, part="mlp")
        return q.float().view(k, 2, b)

    def q_features(self, params, obs: list[torch.Tensor]) -> torch.Tensor:
        """``f(s)`` of both twins of every member, ``[2K, B, …]`` (:meth:`twin_q`)."""
        if self.qvalue.is_mlp:
            return _twice(obs[0])
        with autocast(obs[0].device, self.precision):
            (embedding,) = self.qvalue.vmap(
                self.qvalue.tensors(params, groups=2), *map(_twice, obs), part="gn"
            )
        return embedding

    def sample(self, loc, scale, eps):
        """TanhNormal's ``rsample`` and ``log_prob`` for the given ε: ``u = μ + σ ε``,
        ``a = tanh(u)``, ``log π = Σ log N(u; μ, σ) − Σ log|∂a/∂u|`` (TorchRL's transform and
        torch's Normal, without building the distribution objects)."""
        preimage = loc + eps * scale
        action = self.tanh(preimage)
        base = torch.distributions.Normal(loc, scale, validate_args=False).log_prob(preimage).sum(-1)
        return action, base - self.tanh.log_abs_det_jacobian(preimage, action).sum(-1)

    # -- the loss, in TorchRL SACLoss's three parts ------------------------------------------
    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        """:meth:`qvalue_loss`, :meth:`actor_loss`, :meth:`alpha_loss` of every member, ``[K]``
        each (the critic's ``f(s)`` computed once and shared by the first two)."""
        features = self.q_features(self.qvalue_network_params, self._obs(tensordict, self.q_keys))
        loss_q = self.qvalue_loss(tensordict, features)
        loss_actor, logp = self.actor_loss(tensordict, features.detach())
        out = {"loss_actor": loss_actor, "loss_qvalue": loss_q, "loss_alpha": self.alpha_loss(logp)}
        out |= {"alpha": self.log_alpha.detach().exp(), "entropy": -logp.detach().mean(-1)}
        return TensorDict(out, batch_size=[self.size])

    def qvalue_loss(self, t: TensorDictBase, features=None) -> torch.Tensor:
        """``J_Q = mean_b Σ_i (Q_i(s, a) − y)²`` with the TD(0) target ``y`` of the target critics."""
        keys = self.tensor_keys
        alpha = self.log_alpha.detach().exp()[:, None]
        with torch.no_grad():
            policy = self.policy(self.actor_network_params, self._obs(t, self.obs_keys, "next"))
            a_next, logp_next = self.sample(*policy, t.get(("next", keys.noise)))
            q_next = self.twin_q(self.target_qvalue_network_params, self._obs(t, self.q_keys, "next"), a_next)
            next_value = (q_next - (alpha * logp_next)[:, None]).min(1).values
            reward = t.get(("next", keys.reward)).squeeze(-1)
            terminated = t.get(("next", keys.terminated)).squeeze(-1)
            y = td0_return_estimate(self.gamma, next_value, reward, terminated)
        q = self.twin_q(self.qvalue_network_params, self._obs(t, self.q_keys), t.get(keys.action), features)
        return (q - y[:, None]).pow(2).sum(1).mean(-1)

    def actor_loss(self, t: TensorDictBase, features=None) -> tuple[torch.Tensor, torch.Tensor]:
        """``(J_π, log π(ã|s))``: ``J_π = mean_b (α log π(ã|s) − min_i Q_i(s, ã))``, Q detached
        (``features``: the critic's ``f(s)``, detached, of an earlier call)."""
        alpha = self.log_alpha.detach().exp()[:, None]
        policy = self.policy(self.actor_network_params, self._obs(t, self.obs_keys))
        action, logp = self.sample(*policy, t.get(self.tensor_keys.noise))
        q_obs = self._obs(t, self.q_keys)
        q_pi = self.twin_q(self.qvalue_network_params.detach(), q_obs, action, features).min(1).values
        return (alpha * logp - q_pi).mean(-1), logp

    def alpha_loss(self, logp: torch.Tensor) -> torch.Tensor:
        """``J_α = mean_b (−log α · (log π(ã|s) + H̄))``."""
        return (-self.log_alpha[:, None] * (logp.detach() + self.target_entropy)).mean(-1)

    @staticmethod
    def _obs(t: TensorDictBase, keys, under: str | None = None) -> list[torch.Tensor]:
        return [t.get((under, *k) if under else k) for k in keys]


def _nested(keys) -> list[tuple]:
    return [(k,) if isinstance(k, str) else tuple(k) for k in keys]


def _twice(x: torch.Tensor) -> torch.Tensor:
    """``x`` ``[K, …]`` for both twins of each member: ``[2K, …]`` (member k's twins at 2k, 2k + 1)."""
    return x[:, None].expand(x.shape[0], 2, *x.shape[1:]).flatten(0, 1)

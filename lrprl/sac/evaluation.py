"""Batched evaluation: every member's deterministic policy on its own eval env, the K envs
stepped as one batched TorchRL env and the K policies as one stacked call.

Member k's rows are the episodes its lone evaluation runs: its eval env (its own gymnasium env,
seeded by the frame count) reset when its episode ends, its action ``tanh(μ(s))`` (TanhNormal's
deterministic sample) from its slice of the stack. A member that has its ``eval_episodes``
episodes keeps stepping, unrecorded, until the last member has its own (Walker2d's episodes end
at different steps): its eval env is seeded afresh at the next evaluation.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict

from lrprl.envs import EnvOptions
from lrprl.envs.factory import batch_envs


class BatchedEvaluation:
    """The members' eval envs as one env of batch ``[K]`` (:func:`batch_envs`), their policies
    from the stacked loss's parameters."""

    def __init__(self, members, loss, device):
        self.members, self.loss = members, loss
        self.env = batch_envs(
            [m.eval_env for m in members], [EnvOptions.of_config(m.config) for m in members], device
        )

    @torch.no_grad()
    def run(self, episodes: int, max_steps: int = 10**7) -> list[TensorDict]:
        """``episodes`` deterministic episodes of every member from where its eval env was seeded:
        each member's visited states, its episodes concatenated (``[T_k]``, as
        :func:`lrprl.lrp.algorithm.rollout_states` returns them)."""
        loss, keys = self.loss, self.loss.obs_keys
        finished = torch.zeros(len(self.members), dtype=torch.long)
        td, steps, recorded = self.env.reset(), [], []
        while bool((finished < episodes).any()) and len(steps) < max_steps:
            loc, scale = loss.policy(loss.actor_network_params, [td.get(k).unsqueeze(1) for k in keys])
            td.set("loc", loc.squeeze(1)).set("scale", scale.squeeze(1)).set("action", loss.tanh(td["loc"]))
            td, following = self.env.step_and_maybe_reset(td)
            recorded.append(finished < episodes)
            steps.append(td)
            finished += td["next", "done"].reshape(-1).cpu().long()
            td = following
        trajectory, keep = torch.stack(steps, 1), torch.stack(recorded, 1)
        return [trajectory[k][keep[k]] for k in range(len(self.members))]

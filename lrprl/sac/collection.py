"""Batched collection: every member's env stepped as one TorchRL env of batch ``[K]`` by one
TorchRL ``Collector``, the actions from the stacked policy.

Row k is member k's lone trajectory (tested): its env seeded as a lone run seeds it, its
actions drawn from its own generator — ``ε ~ N(0, I)`` for ``a = tanh(μ + σ ε)`` (TanhNormal's
``rsample``), or in the random phase ``env.rand_action()`` — and on resume its env snapshot,
carried step and generator put back.

``Collector._carrier`` (private; pinned, torchrl 0.15.0, tests/test_pins.py) is the step in
progress (the last observation, the episode's counters and done flags). Its ``state_dict`` does
not include it, and a mid-episode checkpoint that resumes bit for bit needs it.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torchrl.collectors import Collector

from lrprl.envs import EnvOptions, snapshot
from lrprl.envs.factory import batch_envs


class StackedPolicy(torch.nn.Module):
    """The members' policies at once: ``(μ, σ)`` of every member from the stacked loss's
    parameters, then each member's own draw from its own stream (module docstring)."""

    def __init__(self, members, loss):
        super().__init__()
        self.members, self.loss, self.random, self.armed = members, loss, False, False

    @torch.no_grad()
    def forward(self, *obs):
        loss = self.loss
        loc, scale = loss.policy(loss.actor_network_params, [o.unsqueeze(1) for o in obs])
        loc, scale = loc.squeeze(1), scale.squeeze(1)
        if not self.armed:  # (a call outside collection: the collector probing its policy)
            return loc, scale, torch.tanh(loc)
        if self.random:
            draws = []
            for m in self.members:
                with m.stream():  # (the spec draws from torch's global generator)
                    draws.append(m.env.rand_action()["action"])
            return loc, scale, torch.stack(draws).to(loc.device)
        eps = torch.stack([torch.randn(loc.shape[-1], generator=m.generator) for m in self.members])
        return loc, scale, loss.sample(loc, scale, eps.to(loc.device))[0]


class BatchedCollection:
    """The members' envs as one batched env (:func:`lrprl.envs.factory.batch_envs`, over their
    own gymnasium envs) and one ``Collector``: one env step, one policy call and one collector
    step for K members. ``states``: each member's checkpoint state (or None: a fresh start)."""

    def __init__(self, members, loss, device, states):
        config = members[0].config
        budget, frames = config["budget"], members[0].progress.frames
        self.env = batch_envs(
            [m.env for m in members], [EnvOptions.of_config(m.config) for m in members], device=device
        )
        for m in members:
            m.env.set_seed(m.config["seed"] + frames)  # a fresh start's episodes follow the frame count
        self.members, self.policy = members, StackedPolicy(members, loss)
        self.collector = Collector(
            self.env,
            TensorDictModule(self.policy, in_keys=loss.obs_keys, out_keys=["loc", "scale", "action"]),
            frames_per_batch=budget["frames_per_batch"] * len(members),
            total_frames=-1,
            init_random_frames=0,  # the policy draws the random phase's actions, member by member
            device=device,
            auto_register_policy_transforms=False,  # the policies are feed-forward
            trust_policy=True,  # (its parameters are the stack's, on ``device``)
        )
        self.batches = iter(self.collector)
        if any(s is not None for s in states):
            rows = []
            for m, state in zip(members, states):
                snapshot.restore(m.env, state["env"])
                rows.append(TensorDict(state["carrier"], batch_size=[]))
                m.rng = state["torch_rng"]
            self.collector._carrier.update(
                torch.stack(rows).to(self.collector._carrier.device)
            )  # (pinned: module docstring)

    def collect(self, random: bool) -> list[TensorDict]:
        """One batch of ``frames_per_batch`` steps for every member: ``[member's batch, …]``."""
        self.policy.random, self.policy.armed = random, True
        try:
            batch = next(self.batches)
        finally:
            self.policy.armed = False
        return list(batch.unbind(0))

    def state(self, k: int) -> dict:
        """Where member ``k`` stands: its env snapshot and carried step (for its checkpoint)."""
        m = self.members[k]
        return {
            "env": snapshot.snapshot(m.env),
            "carrier": self.collector._carrier[k].clone().to_dict(),
        }  # (pinned)

    def without(self, keep: list[int], loss, device) -> BatchedCollection:
        """A collection of members ``keep`` only, each where it stands (after mates left)."""
        members = [self.members[k] for k in keep]
        states = [self.state(k) | {"torch_rng": self.members[k].rng} for k in keep]
        self.shutdown()
        return BatchedCollection(members, loss, device, states)

    def shutdown(self) -> None:
        self.collector.shutdown()

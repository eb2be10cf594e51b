"""The members' SAC state stacked along the member axis: the loss (:class:`StackedSACLoss`),
TorchRL's ``SoftUpdate`` of the target critics, one Adam, and the draw of every member's batch
from its own replay buffer and generator."""

from __future__ import annotations

import torch
from tensordict import TensorDict
from torchrl.objectives import SoftUpdate

from lrprl.nets.builders import critic_kind
from lrprl.nets.builders import obs_keys as obs_keys_of
from lrprl.sac.loss import LOSSES, StackedSACLoss
from lrprl.sac.member import Member
from lrprl.sac.member_state import load_member_sac, load_moments


class Stack:
    """The members' SAC state stacked: the loss, its ``SoftUpdate`` and one Adam."""

    def __init__(self, members: list[Member], keys, states: list[dict | None]):
        config = members[0].config
        sac = config["sac"]
        self.n_actions = n_actions = members[0].env.action_spec.shape[-1]
        spec = members[0].env.action_spec.space
        if not (torch.all(spec.low == -1) and torch.all(spec.high == 1)):
            raise ValueError("the policies' actions must lie in [-1, 1] (TanhNormal without rescaling)")
        self.loss = StackedSACLoss(
            [m.policy_net for m in members],
            [m.qvalues for m in members],
            keys,
            q_keys=obs_keys_of(critic_kind(config["net"])),
            alpha_init=sac["alpha_init"],
            target_entropy=-n_actions if sac.get("target_entropy") is None else sac["target_entropy"],  # −|A|
            precision=sac["precision"],
        ).make_value_estimator(gamma=sac["gamma"])
        self.target = SoftUpdate(self.loss, tau=sac["tau"])
        self.optimizer = torch.optim.Adam(self.loss.parameters(), lr=sac["lr"], foreach=True)
        for k, state in enumerate(states):
            if state is not None:
                load_member_sac(self.loss, k, state["sac"])
        load_moments(self.optimizer, [(s or {}).get("optimizer") or {} for s in states])

    def step(self, out) -> None:
        """One Adam step on the members' summed losses, then the soft target update."""
        total = sum(out[key] for key in LOSSES).sum()
        self.optimizer.zero_grad(set_to_none=True)
        total.backward()
        self.optimizer.step()
        self.target.step()

    def sample(self, members: list[Member], device) -> TensorDict:
        """Every member's batch ``[K, B]`` with its draws ε' (``("next", "noise")``) and ε
        (``noise``), from its own generator in the order ``SACLoss`` draws them — the batch
        indices (as TorchRL's ``RandomSampler``: ``randint(len(buffer), (B,))``), ε', ε — so a
        member draws what its lone run draws. The rows are gathered from the members' storages
        directly, one ``index_select`` per key (what ``buffer.sample()`` returns, without its
        per-call TensorDict work)."""
        size, n_actions = members[0].config["sac"]["batch_size"], self.n_actions
        keys = self.loss.batch_keys
        columns = [[] for _ in keys]
        noises = ([], [])
        for m in members:
            storage = m.buffer.storage
            index = torch.randint(0, len(storage), (size,), generator=m.generator)
            for noise in noises:
                noise.append(torch.randn(size, n_actions, generator=m.generator))
            # pinned: torchrl 0.15.0 — LazyTensorStorage holds its rows as the TensorDict ``_storage``;
            # its columns indexed directly, the hot path (tests/test_pins.py)
            data, index = storage._storage, index.to(storage.device)
            for column, key in zip(columns, keys):
                column.append(data.get(key).index_select(0, index))
        batch = TensorDict({}, batch_size=[len(members), size], device=device)
        for key, column in zip(keys, columns):
            batch.set(key, torch.stack(column).to(device))
        batch.set(("next", "noise"), torch.stack(noises[0]).to(device))
        return batch.set("noise", torch.stack(noises[1]).to(device))

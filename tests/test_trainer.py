"""The trainer's batched paths against what each member would do alone with TorchRL's own
pieces: the stacked sample against ``buffer.sample()`` and ``normal_`` in the member's stream,
the batched evaluation against :func:`lrprl.lrp.algorithm.rollout_states` of its lone actor."""

import pytest
import torch
from helpers import config, sequential_rollouts
from torchrl.envs.utils import ExplorationType, set_exploration_type

from lrprl.nets.builders import obs_keys
from lrprl.runs.run import config_hash, plain_config
from lrprl.sac.loop import Trainer
from lrprl.sac.member import open_member
from lrprl.sac.member_state import export_policy


@pytest.fixture(params=["mlp", "gn"])
def trainer(request, tmp_path):
    """Two members (Walker2d: episodes of different lengths) with some frames in their buffers
    and a few updates behind them."""
    net = request.param
    cfg = plain_config(config("env=walker2d", f"net={net}", "budget.eval_episodes=3"))
    members = []
    for seed in (0, 1):
        c = cfg | {"seed": seed}
        (tmp_path / f"seed{seed}").mkdir()
        members.append(
            open_member(c, config_hash(c), tmp_path / f"seed{seed}", None, torch.device("cpu"), [])
        )
    trainer = Trainer(members, obs_keys(net), torch.device("cpu"))
    for _ in range(2):
        trainer.collect()
    trainer.update(3)
    yield trainer
    trainer.collection.shutdown()
    for m in members:
        m.finish("done")


def test_the_stacked_sample_is_each_members_buffer_sample_and_draws(trainer):
    states = [m.rng.clone() for m in trainer.members]
    expected = []
    for m in trainer.members:
        with m.stream():  # what lrprl 0.2 drew: TorchRL's sampler, then ε', ε from torch's generator
            batch = m.buffer.sample().select(*trainer.stack.loss.batch_keys)
            batch["next", "noise"] = torch.empty(batch["action"].shape).normal_()
            batch["noise"] = torch.empty(batch["action"].shape).normal_()
        expected.append(batch)
    after = [m.rng.clone() for m in trainer.members]
    for m, state in zip(trainer.members, states):
        m.rng = state
    got = trainer.stack.sample(trainer.members, trainer.device)
    assert got.batch_size == torch.Size([2, trainer.config["sac"]["batch_size"]])
    for k, e in enumerate(expected):
        assert set(got[k].keys(True, True)) == set(e.keys(True, True))
        for key in e.keys(True, True):
            assert torch.equal(got[k].get(key), e.get(key)), key
    assert all(torch.equal(m.rng, a) for m, a in zip(trainer.members, after))  # the streams moved alike
    assert not torch.equal(got[0]["noise"], got[1]["noise"])  # and are the members' own


def test_the_batched_evaluation_is_each_members_lone_rollout(trainer):
    """The same episodes as the lone rollout: the same starts (the eval env seeded by the frame
    count), the lone actor's action at every visited state. (The stacked policy's matmul rounds
    apart from the lone ``nn.Linear``'s by ~1e-7, which a chaotic Walker2d grows along an
    episode, so later states are compared through the actions, not to a second rollout.)"""
    episodes = trainer.budget["eval_episodes"]
    for m in trainer.members:
        m.seed_evaluation()
    batched = trainer.evaluation.run(episodes)
    for k, (m, states) in enumerate(zip(trainer.members, batched)):
        export_policy(trainer.stack.loss, k, m.policy_net)
        m.seed_evaluation()
        alone = sequential_rollouts(m.eval_env, m.actor, episodes)
        done = states["next", "done"].squeeze(-1)
        assert int(done.sum()) == episodes and bool(done[-1])
        starts = torch.cat([torch.tensor([0]), torch.nonzero(done).flatten()[:-1] + 1])
        alone_starts = torch.nonzero(alone["step_count"].squeeze(-1) == 0).flatten()
        key = obs_keys(m.config["net"]["kind"])[0]
        assert torch.equal(states.get(key)[starts], alone.get(key)[alone_starts])  # the same resets
        assert torch.equal(states["step_count"][starts], torch.zeros_like(states["step_count"][starts]))
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            lone_actions = m.actor(states.select(*m.actor.in_keys).clone())["action"]
        torch.testing.assert_close(states["action"], lone_actions, rtol=1e-5, atol=1e-6)
    assert len({len(s) for s in batched}) == 2  # episodes of different lengths: the rows cut apart

"""Checkpoints: the replay buffer's ring order survives a save/load."""

import pytest
import torch
from tensordict import TensorDict
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

from lrprl.runs import checkpoint

pytestmark = pytest.mark.fast


def buffer(size=5):
    return TensorDictReplayBuffer(storage=LazyTensorStorage(size), batch_size=2)


def items(values):
    return TensorDict({"x": torch.as_tensor(values, dtype=torch.float32)}, batch_size=[len(values)])


def contents(b):
    return sorted(b.storage.get(torch.arange(len(b)))["x"].tolist())


@pytest.mark.parametrize("filled", [3, 5, 8, 13])
def test_a_restored_ring_overwrites_the_same_oldest_transition_next(tmp_path, filled):
    original = buffer()
    original.extend(items(range(filled)))
    checkpoint.save(tmp_path, filled, {"frames": filled}, original)
    restored = buffer()
    _, state, skipped = checkpoint.restore(tmp_path, restored)
    assert state == {"frames": filled} and skipped == []
    assert contents(restored) == contents(original)
    for more in ([100.0], [101.0, 102.0, 103.0]):  # the next writes evict the same transitions
        original.extend(items(more))
        restored.extend(items(more))
        assert contents(restored) == contents(original)

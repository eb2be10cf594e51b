"""The training code with the device as a parameter: on every device this machine has (the CPU
here; CUDA where there is one), every tensor the update step touches lives on that device — the
replay buffers, the stacked networks and their target copies, the optimizer's moments, the GN's
aggregation matrices — and a batch of updates runs. It needs a CUDA device: on a CPU-only
machine every tensor is on the CPU whatever the code does, so the check could not fail there.
The GPU check (bench/gpu_check.sh) runs it."""

import pytest
import torch
from helpers import config

from lrprl.nets.builders import obs_keys
from lrprl.runs.checks import resolve_device
from lrprl.runs.run import config_hash, plain_config
from lrprl.sac.loop import Trainer
from lrprl.sac.loss import batch_keys
from lrprl.sac.member import open_member


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA (on the CPU it cannot fail)")
@pytest.mark.parametrize("device", ["cuda"])
@pytest.mark.parametrize("net", ["mlp", "gn"])
def test_every_tensor_of_an_update_lives_on_the_device(device, net, tmp_path):
    cfg = plain_config(config("env=walker2d", f"net={net}", f"device={device}"))
    dev = resolve_device(device)
    members = []
    for seed in range(2):
        c = cfg | {"seed": seed}
        (tmp_path / f"seed{seed}").mkdir()
        m = open_member(c, config_hash(c), tmp_path / f"seed{seed}", None, dev, [])
        m.buffer.extend(m.env.rollout(100, break_when_any_done=False).select(*batch_keys(obs_keys(net))))
        members.append(m)
    trainer = Trainer(members, obs_keys(net), dev)
    trainer.update(3)
    trainer.collection.shutdown()
    stack = trainer.stack
    assert trainer.members == members and all(m.progress.updates == 3 for m in members)
    on = {t.device.type for t in (*stack.loss.parameters(), *stack.loss.buffers())}
    on |= {
        v.device.type
        for s in stack.optimizer.state.values()
        for v in s.values()
        if torch.is_tensor(v) and v.dim()
    }
    for m in members:
        on |= {
            m.buffer.storage._storage.device.type
            if hasattr(m.buffer.storage._storage, "device")
            else dev.type
        }
        on |= {p.device.type for p in m.actor.parameters()}
        buffers = list(m.actor.buffers())  # the GN's aggregation matrices
        assert buffers or net == "mlp"
        on |= {b.device.type for b in buffers}
        m.finish("done")
    assert on == {dev.type}

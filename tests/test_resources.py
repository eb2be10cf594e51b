"""lrprl.resources: the memory a job asks the scheduler for, from its runs' replay buffers."""

import math

import pytest

from lrprl.resources import GIB, job_mem_gb, row_bytes


@pytest.mark.parametrize("env,net", [("fetch_reach", "mlp"), ("walker2d", "gn")])
def test_memory_is_a_base_plus_each_runs_replay_buffer_measured_on_the_env(env, net):
    row = row_bytes(env, net)
    assert 100 < row < 2000  # float32 observations (and next), action, reward, done flag
    config = {"env": {"name": env}, "net": {"kind": net}, "sac": {"buffer_size": 1_000_000}}
    one = job_mem_gb(config | {"ensemble": {"size": 1, "settings": []}})
    ten = job_mem_gb(config | {"ensemble": {"size": 5, "settings": ["standard", "block:x"]}})
    assert one == math.ceil(2.0 + 0.25 + 1_000_000 * row / GIB)
    assert ten == math.ceil(2.0 + 10 * 0.25 + 10 * 1_000_000 * row / GIB) and ten > one

"""lrprl.runs.resources: the memory a job asks the scheduler for, from its runs' replay buffers —
checked against the bytes a real run's replay buffer takes once it holds its first batch."""

import pytest
import torch
from helpers import config

from lrprl.nets.builders import obs_keys
from lrprl.runs.resources import GIB, job_mem_gb, row_bytes
from lrprl.runs.run import config_hash, plain_config
from lrprl.sac.loss import batch_keys
from lrprl.sac.member import open_member


@pytest.mark.parametrize(
    "env,net,critic", [("fetch_reach", "mlp", None), ("walker2d", "gn", None), ("walker2d", "gn", "mlp")]
)
def test_a_runs_buffer_takes_what_the_job_asks_for_it(env, net, critic, tmp_path):
    overrides = [f"env={env}", f"net={net}", "sac.buffer_size=4000"] + (
        [f"net.critic={critic}"] if critic else []
    )
    cfg = plain_config(config(*overrides))
    member = open_member(cfg, config_hash(cfg), tmp_path, None, torch.device("cpu"), [])
    try:  # the trainer's own buffer, filled as the trainer fills it: its storage is allocated whole
        rollout = member.env.rollout(10, break_when_any_done=False)
        keys = list(dict.fromkeys(obs_keys(net) + obs_keys(critic or net)))  # what the loss reads
        member.buffer.extend(rollout.select(*batch_keys(keys)))
        taken = member.buffer.storage._storage.bytes()
    finally:
        member.finish("done")
    assert taken == 4000 * row_bytes(cfg)
    if critic:  # the MLP critic's flat observation is stored beside the GN actor's graph
        assert row_bytes(cfg) > row_bytes(cfg | {"net": cfg["net"] | {"critic": None}})
    one = job_mem_gb(cfg | {"ensemble": {"size": 1, "settings": []}})
    ten = job_mem_gb(cfg | {"ensemble": {"size": 5, "settings": ["standard", "block:x"]}})
    assert one * GIB >= 2 * GIB + taken and ten * GIB >= 2 * GIB + 10 * taken
    big = cfg | {"sac": cfg["sac"] | {"buffer_size": 10_000_000}, "ensemble": {"size": 5, "settings": []}}
    assert job_mem_gb(big) * GIB >= 5 * 2500 * taken  # 10M rows a run: scales with what a buffer holds


def test_the_launchers_resolver_sizes_a_job_from_the_groups_it_reads():
    """``${lrprl.job_mem_gb:}`` resolves while Hydra composes the launcher: only env, net, sac and
    ensemble are there to read; it asks what :func:`job_mem_gb` of the whole config does."""
    from omegaconf import OmegaConf

    from lrprl.runs.resolvers import job_mem_gb as resolver

    cfg = plain_config(config("env=walker2d", "net=gn", "net.critic=mlp", "ensemble.size=3"))
    partial = OmegaConf.create({k: cfg[k] for k in ("env", "net", "sac", "ensemble")})
    assert resolver(2.0, 0.25, _root_=partial) == job_mem_gb(cfg) >= 3

"""Seed ensembles: K runs in one process, each the run it would be alone."""

import json
import os
import subprocess
import sys

import pytest
import torch
from helpers import TINY, config

from lrprl import run
from lrprl.config import member_configs, seed_starts, setting_packs
from lrprl.ensemble import (
    BatchedCollection,
    LoneCollectors,
    StackedSAC,
    _CannotBatch,
    _obs_keys,
    train_ensemble,
)
from lrprl.envs import make_env
from lrprl.envs.entities import entity_graph
from lrprl.mcap_log import read_log
from lrprl.sac import build, train, update
from lrprl.setting import Setting, all_settings

SHORT = ["env=walker2d", "budget.total_frames=500", "budget.eval_every=250", "budget.checkpoint_every=250"]
BIN = os.path.dirname(sys.executable)


def filled_agent(cfg: dict, seed: int):
    torch.manual_seed(seed)
    agent = build(cfg, torch.device("cpu"))
    drop = ["observation", ("next", "observation")] if cfg["net"]["kind"] == "gn" else []
    agent.buffer.extend(agent.env.rollout(300, break_when_any_done=False).exclude(*drop))
    return agent


@pytest.mark.parametrize("net", ["mlp", "gn"])
def test_the_stacked_update_is_torchrls_sacloss(net):
    """Same batch and same draws: the batched losses equal SACLoss's, and after 3 steps every
    parameter, target and Adam moment equals the lone update's."""
    cfg = run.plain_config(config("env=walker2d", f"net={net}"))
    lone, other = filled_agent(cfg, 0), filled_agent(cfg, 1)
    stack = StackedSAC([filled_agent(cfg, 0), other], cfg["sac"], _obs_keys(cfg), torch.device("cpu"))
    for step in range(3):
        torch.manual_seed(100 + step)
        batch = lone.buffer.sample()
        state = torch.get_rng_state()
        ref = update(lone.loss, lone.target, lone.optimizer, batch.clone())
        torch.set_rng_state(state)
        draws = [torch.empty(batch["action"].shape).normal_() for _ in range(2)]
        noise = [torch.stack([d, torch.randn_like(d)]) for d in draws]  # member 1: other draws
        out = stack.losses(torch.stack([batch, other.buffer.sample()]), *noise)
        for key in ("loss_actor", "loss_qvalue", "loss_alpha", "alpha", "entropy"):
            assert out[key][0].item() == pytest.approx(ref[key].item(), rel=1e-6, abs=1e-6), key
        stack.step(out)
    stack.export(0, other)  # member 0's state, written into an agent
    for a, b in zip(lone.loss.state_dict().values(), other.loss.state_dict().values()):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-6)
    for a, b in zip(
        lone.optimizer.state_dict()["state"].values(), other.optimizer.state_dict()["state"].values()
    ):
        for key in ("exp_avg", "exp_avg_sq"):
            torch.testing.assert_close(a[key], b[key], rtol=1e-4, atol=1e-8)


def curve(result):
    return [(e["frame"], e["return"]) for e in result["eval_curve"]]


def train_losses(run_dir):
    return [
        (m["frame"], m["loss_qvalue"], m["loss_actor"])
        for m in read_log(run_dir / "run.mcap").topic("/train")
    ]


@pytest.fixture(scope="module")
def ensemble_of_three(tmp_path_factory):
    root = tmp_path_factory.mktemp("ensemble")
    results = train_ensemble(config("net=mlp", *SHORT), {s: root / f"seed{s}" for s in (0, 1, 2)})
    return root, results


def test_a_member_trains_as_it_would_alone(ensemble_of_three, tmp_path):
    root, results = ensemble_of_three
    alone = train(config("net=mlp", *SHORT, "seed=1"), tmp_path / "alone")
    assert all(r["status"] == "done" for r in results.values())
    assert results[1]["config_hash"] == alone["config_hash"]  # the same run, wherever it trained
    assert [f for f, _ in curve(results[1])] == [f for f, _ in curve(alone)] == [250, 500]
    assert [r for _, r in curve(results[1])] == pytest.approx([r for _, r in curve(alone)], rel=1e-5)
    mine, lone = train_losses(root / "seed1"), train_losses(tmp_path / "alone")
    assert len(mine) == len(lone) >= 5  # 300 updates, logged after every batch of 50
    assert [x for row in mine for x in row] == pytest.approx([x for row in lone for x in row], rel=1e-4)
    assert curve(results[0]) != curve(results[1]) != curve(results[2])  # seeds differ
    for seed in (0, 1, 2):  # each member has the lone run's files
        folder = root / f"seed{seed}"
        assert json.loads((folder / "result.json").read_text())["config"]["seed"] == seed
        assert read_log(folder / "run.mcap").metadata["config"]
        assert run.checkpoint_hash(folder) == results[seed]["config_hash"]


def test_done_members_are_not_retrained_and_a_killed_ensemble_resumes_exactly(ensemble_of_three, tmp_path):
    root, results = ensemble_of_three
    done = {p: p.stat().st_mtime_ns for p in root.rglob("run.mcap")}
    again = train_ensemble(config("net=mlp", *SHORT), {s: root / f"seed{s}" for s in (0, 1, 2)})
    assert {p: p.stat().st_mtime_ns for p in root.rglob("run.mcap")} == done
    assert {s: curve(r) for s, r in again.items()} == {s: curve(r) for s, r in results.items()}

    class Killed(Exception):
        pass

    def kill_after_the_first_checkpoint(frames, states, agent, writer):
        if frames == 300:  # checkpoint at 250 already written
            raise Killed

    dirs = {s: tmp_path / f"seed{s}" for s in (0, 1, 2)}
    with pytest.raises(Killed):
        train_ensemble(
            config("net=mlp", *SHORT, "budget.eval_every=150"),
            dirs,
            on_eval_of=lambda c: [kill_after_the_first_checkpoint],
        )
    assert json.loads((dirs[0] / "result.json").read_text())["status"] == "failed"
    resumed = train_ensemble(config("net=mlp", *SHORT, "budget.eval_every=150"), dirs)
    straight = train_ensemble(
        config("net=mlp", *SHORT, "budget.eval_every=150"),
        {s: tmp_path / "straight" / f"seed{s}" for s in (0, 1, 2)},
    )
    for seed in (0, 1, 2):
        assert resumed[seed]["status"] == "done"
        assert curve(resumed[seed]) == curve(straight[seed])  # bit for bit
        assert read_log(dirs[seed] / "run.mcap").topic("/resume")


def test_a_diverging_member_is_frozen_and_the_others_go_on(ensemble_of_three, tmp_path):
    root, results = ensemble_of_three

    def on_eval_of(config):
        def poison(frames, states, agent, writer):  # seed 2's buffer turns NaN after its first eval
            if config["seed"] == 2 and frames == 250:
                agent.buffer.storage._storage.get(("next", "reward")).fill_(float("nan"))

        return [poison]

    out = train_ensemble(config("net=mlp", *SHORT), {s: tmp_path / f"seed{s}" for s in (0, 1, 2)}, on_eval_of)
    assert out[2]["status"] == "diverged" and "non-finite" in out[2]["error"]
    assert out[2]["frames"] == 300 and curve(out[2]) == curve(results[2])[:1]
    for seed in (0, 1):  # its mates finish exactly as they did without it
        assert out[seed]["status"] == "done" and curve(out[seed]) == curve(results[seed])
    assert json.loads((tmp_path / "seed2" / "result.json").read_text())["status"] == "diverged"


def test_bf16_autocast_stays_close_to_fp32():
    cfg = run.plain_config(config("env=walker2d", "net=gn"))
    agent = filled_agent(cfg, 0)
    stacks = {
        p: StackedSAC([agent], cfg["sac"] | {"precision": p}, _obs_keys(cfg), torch.device("cpu"))
        for p in ("fp32", "bf16")
    }
    batch = torch.stack([agent.buffer.sample()])
    noise = [torch.randn(batch["action"].shape) for _ in range(2)]
    out = {p: s.losses(batch, *noise) for p, s in stacks.items()}
    for key in ("loss_actor", "loss_qvalue"):
        assert out["bf16"][key].item() != out["fp32"][key].item()  # it did compute in bf16
        assert out["bf16"][key].item() == pytest.approx(out["fp32"][key].item(), rel=0.05, abs=0.05)


@pytest.mark.fast
def test_seeds_pack_into_ensembles_that_divide_them():
    assert seed_starts(30, 10) == "range(0,30,10)" and seed_starts(30, 1) == "range(0,30,1)"
    with pytest.raises(ValueError, match="valid: 1, 2, 3, 5, 6, 10, 15, 30"):
        seed_starts(30, 7)
    assert [c["seed"] for c in member_configs({"seed": 4, "ensemble": {"size": 3}})] == [4, 5, 6]
    assert [c["seed"] for c in member_configs({"seed": 4})] == [4]


def test_a_sweep_packs_seeds_into_one_job_per_setting(tmp_path):
    sweep = tmp_path / "sweep"
    cmd = [
        os.path.join(BIN, "lrprl-train"), "-m", *TINY, "net=mlp", "env=fetch_reach",
        "hydra/launcher=submitit_local_preset", "ensemble.size=2", "seed=0", "setting=standard,block:wrist_roll",
        f"hydra.sweep.dir={sweep}",
    ]  # fmt: skip
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    results = {
        str(p.parent.relative_to(sweep)): json.loads(p.read_text()) for p in sweep.rglob("result.json")
    }
    assert sorted(results) == [
        f"fetch_reach/mlp/{tag}/seed{s}" for tag in ("block-lock-wrist_roll", "standard") for s in (0, 1)
    ]
    assert all(r["status"] == "done" for r in results.values())
    assert len(list(sweep.glob(".submitit/*/*_result.pkl"))) == 2  # one job per setting


def test_an_ensemble_size_that_does_not_divide_the_seeds_stops_the_sweep_before_any_job(tmp_path):
    cmd = [
        os.path.join(BIN, "lrprl-train"), "-m", "+experiment=fetch_reach_evaluation", "ensemble.size=3",
        f"hydra.sweep.dir={tmp_path / 'sweep'}",
    ]  # fmt: skip
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 1
    assert "ensemble.size=3 does not divide the sweep's 10 seeds; valid: 1, 2, 5, 10" in proc.stderr
    assert not (tmp_path / "sweep" / "fetch_reach").exists()


@pytest.mark.fast
@pytest.mark.parametrize("env", ["fetch_reach", "walker2d"])
def test_setting_packs_hold_every_setting_once_and_one_network_shape_each(env):
    """MLP packs: each setting once; within a pack one observation shape, across packs distinct
    (checked on the real envs); GN: standard with the blockings, every occlusion alone."""
    packs = [p.split(",") for p in setting_packs(env, "mlp")[1:-1].split("],[")]
    assert sorted(s for p in packs for s in p) == sorted(str(s) for s in all_settings(entity_graph(env)))
    shapes = []
    for pack in packs:
        dims = set()
        for text in pack:
            setting = Setting.parse(text)
            kwargs = setting.env_kwargs() if setting.kind == "occlude" else {}
            dims.add(make_env(env, **kwargs).observation_spec["observation"].shape[-1])
        assert len(dims) == 1, pack
        shapes.append(dims.pop())
    assert len(set(shapes)) == len(packs)
    if env == "fetch_reach":
        assert [len(p) for p in packs] == [8, 7, 1] and packs[0][0] == "standard"
    gn = setting_packs(env, "gn")
    assert gn.count("[") == 1 + sum(s.kind == "occlude" for s in all_settings(entity_graph(env)))


@pytest.mark.fast
def test_a_job_of_a_pack_trains_every_setting_for_every_seed():
    job = {"seed": 5, "setting": "standard", "ensemble": {"size": 2, "settings": ["standard", "block:foot"]}}
    runs = [(c["setting"], c["seed"]) for c in member_configs(job)]
    assert runs == [("standard", 5), ("standard", 6), ("block:foot", 5), ("block:foot", 6)]
    with pytest.raises(ValueError, match="must be ensemble.settings' first"):
        member_configs(job | {"setting": "block:foot"})


@pytest.mark.parametrize("collection", ["batched", "lone collectors"])
def test_settings_of_one_shape_train_together_each_as_it_would_alone(tmp_path, monkeypatch, collection):
    """Through one batched env (the default), and through a collector per member (the fallback,
    e.g. for checkpoints without an env snapshot)."""

    def refuse(*_):
        if collection == "batched":
            raise AssertionError("the members should step one batched env")
        raise _CannotBatch("testing the fallback")

    monkeypatch.setattr(LoneCollectors if collection == "batched" else BatchedCollection, "__init__", refuse)
    cfg = config("net=mlp", *SHORT)
    dirs = {("standard", 1): tmp_path / "standard/seed1", ("block:foot", 1): tmp_path / "block/seed1"}
    packed = train_ensemble(cfg, dirs)
    alone = train(config("net=mlp", *SHORT, "seed=1", "setting=block:foot"), tmp_path / "alone")
    mine = packed[("block:foot", 1)]
    assert mine["status"] == "done" and mine["config_hash"] == alone["config_hash"]
    assert [r for _, r in curve(mine)] == pytest.approx([r for _, r in curve(alone)], rel=1e-5)
    assert curve(packed[("standard", 1)]) != curve(mine)  # a blocked foot is another run


@pytest.mark.fast
def test_settings_of_different_shapes_are_refused_before_anything_is_written(tmp_path):
    dirs = {("standard", 0): tmp_path / "a", ("occlude:torso", 0): tmp_path / "b"}
    with pytest.raises(ValueError, match=r"mixes network shapes \(standard \| occlude:torso\)"):
        train_ensemble(config("net=mlp", *SHORT), dirs)
    assert not any(tmp_path.iterdir())

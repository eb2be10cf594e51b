"""Seed ensembles: K runs in one process, each the run it would be alone."""

import json
import os
import subprocess
import sys

import pytest
import torch
from helpers import ROBOTS, TINY, config, run_app, train_run

from lrprl.envs import make_env
from lrprl.envs.entities import entity_graph
from lrprl.envs.setting import Setting, all_settings
from lrprl.runs import run
from lrprl.runs.config import member_configs
from lrprl.runs.mcap_log import read_log
from lrprl.runs.resolvers import seed_starts, setting_packs
from lrprl.sac import train
from lrprl.sac.loss import StackedSACLoss

SHORT = ["env=walker2d", "budget.total_frames=500", "budget.eval_every=250", "budget.checkpoint_every=250"]
BIN = os.path.dirname(sys.executable)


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
    results = train(config("net=mlp", *SHORT), {s: root / f"seed{s}" for s in (0, 1, 2)})
    return root, results


def test_a_member_trains_as_it_would_alone(ensemble_of_three, tmp_path):
    root, results = ensemble_of_three
    alone = train_run(config("net=mlp", *SHORT, "seed=1"), tmp_path / "alone")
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
    again = train(config("net=mlp", *SHORT), {s: root / f"seed{s}" for s in (0, 1, 2)})
    assert {p: p.stat().st_mtime_ns for p in root.rglob("run.mcap")} == done
    assert {s: curve(r) for s, r in again.items()} == {s: curve(r) for s, r in results.items()}

    class Killed(Exception):
        pass

    def kill_after_the_first_checkpoint(frames, states, actor, graph, writer):
        if frames == 300:  # checkpoint at 250 already written
            raise Killed

    dirs = {s: tmp_path / f"seed{s}" for s in (0, 1, 2)}
    with pytest.raises(Killed):
        train(
            config("net=mlp", *SHORT, "budget.eval_every=150"),
            dirs,
            on_eval_of=lambda c: [kill_after_the_first_checkpoint],
        )
    assert json.loads((dirs[0] / "result.json").read_text())["status"] == "failed"
    resumed = train(config("net=mlp", *SHORT, "budget.eval_every=150"), dirs)
    straight = train(
        config("net=mlp", *SHORT, "budget.eval_every=150"),
        {s: tmp_path / "straight" / f"seed{s}" for s in (0, 1, 2)},
    )
    for seed in (0, 1, 2):
        assert resumed[seed]["status"] == "done"
        assert curve(resumed[seed]) == curve(straight[seed])  # bit for bit
        assert read_log(dirs[seed] / "run.mcap").topic("/resume")


def test_a_diverging_member_is_frozen_and_the_others_go_on(ensemble_of_three, tmp_path, monkeypatch):
    root, results = ensemble_of_three
    forward, poisoned = StackedSACLoss.forward, []

    def on_eval_of(config):
        def poison(frames, states, actor, graph, writer):  # seed 2's loss turns NaN after its first eval
            if config["seed"] == 2 and frames == 250:
                poisoned.append(frames)

        return [poison]

    def nan_for_seed_2(self, td):
        out = forward(self, td)
        if poisoned and self.size == 3:
            out["loss_qvalue"][2] = float("nan")
        return out

    monkeypatch.setattr(StackedSACLoss, "forward", nan_for_seed_2)
    out = train(config("net=mlp", *SHORT), {s: tmp_path / f"seed{s}" for s in (0, 1, 2)}, on_eval_of)
    assert out[2]["status"] == "diverged" and "non-finite" in out[2]["error"]
    assert out[2]["frames"] == 300 and curve(out[2]) == curve(results[2])[:1]
    for seed in (0, 1):  # its mates finish exactly as they did without it
        assert out[seed]["status"] == "done" and curve(out[seed]) == curve(results[seed])
    assert json.loads((tmp_path / "seed2" / "result.json").read_text())["status"] == "diverged"


def test_callbacks_see_the_member_as_it_would_be_alone(ensemble_of_three, tmp_path):
    """An evaluation callback gets the member's own policy, freshly trained, in an ensemble as alone."""
    seen = {}

    def on_eval_of(config):
        def record(frames, states, actor, graph, writer):
            seen[(config["seed"], frames, len(seen_sizes))] = {
                k: v.clone() for k, v in actor.state_dict().items()
            }

        return [record]

    seen_sizes = []
    train(config("net=mlp", *SHORT), {s: tmp_path / f"three/seed{s}" for s in (0, 1, 2)}, on_eval_of)
    seen_sizes.append(1)
    train(config("net=mlp", *SHORT, "seed=1"), {1: tmp_path / "alone"}, on_eval_of)
    for frames in (250, 500):
        mine, alone = seen[(1, frames, 0)], seen[(1, frames, 1)]
        assert mine.keys() == alone.keys()
        for key in mine:
            torch.testing.assert_close(mine[key], alone[key], rtol=1e-4, atol=1e-5)
    assert not torch.equal(next(iter(seen[(1, 250, 0)].values())), next(iter(seen[(1, 500, 0)].values())))


@pytest.mark.fast
def test_seeds_pack_into_ensembles_that_divide_them():
    assert seed_starts(30, 10) == "range(0,30,10)" and seed_starts(30, 1) == "range(0,30,1)"
    with pytest.raises(ValueError, match="valid: 1, 2, 3, 5, 6, 10, 15, 30"):
        seed_starts(30, 7)
    assert [c["seed"] for c in member_configs({"seed": 4, "ensemble": {"size": 3}})] == [4, 5, 6]
    assert [c["seed"] for c in member_configs({"seed": 4})] == [4]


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
@pytest.mark.parametrize("env", ROBOTS)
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


def test_settings_of_one_shape_train_together_each_as_it_would_alone(tmp_path):
    cfg = config("net=mlp", *SHORT)
    dirs = {("standard", 1): tmp_path / "standard/seed1", ("block:foot", 1): tmp_path / "block/seed1"}
    packed = train(cfg, dirs)
    alone = train_run(config("net=mlp", *SHORT, "seed=1", "setting=block:foot"), tmp_path / "alone")
    mine = packed[("block:foot", 1)]
    assert mine["status"] == "done" and mine["config_hash"] == alone["config_hash"]
    assert [r for _, r in curve(mine)] == pytest.approx([r for _, r in curve(alone)], rel=1e-5)
    assert curve(packed[("standard", 1)]) != curve(mine)  # a blocked foot is another run


@pytest.mark.fast
def test_settings_of_different_shapes_are_refused_before_anything_is_written(tmp_path):
    dirs = {("standard", 0): tmp_path / "a", ("occlude:torso", 0): tmp_path / "b"}
    with pytest.raises(ValueError, match=r"mixes network shapes \(standard \| occlude:torso\)"):
        train(config("net=mlp", *SHORT), dirs)
    assert not any(tmp_path.iterdir())


def cli(*args, timeout=600):
    flags = [a for a in args if a == "-m"]  # Hydra's flags before the overrides
    proc = run_app("lrprl-train", *flags, *TINY, "net=mlp", *(a for a in args if a != "-m"), timeout=timeout)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc


def test_an_ensemble_with_a_run_dir_of_the_users_own_lays_its_members_below_it(tmp_path):
    mine = tmp_path / "curves" / "mlp"
    cli("ensemble.size=2", f"hydra.run.dir={mine}")
    assert sorted(str(p.parent.relative_to(tmp_path)) for p in tmp_path.rglob("result.json")) == [
        "curves/mlp/standard/seed0",
        "curves/mlp/standard/seed1",
    ]


def test_a_packed_run_and_its_lone_twin_are_one_run_whichever_trains_first(tmp_path):
    pack = ["-m", "ensemble.settings=[standard,block:wrist_roll]", "setting=${ensemble.settings.0}"]
    twin = "fetch_reach/mlp/block-lock-wrist_roll/seed0"
    cli(*pack, f"hydra.sweep.dir={tmp_path / 'a'}")
    log = tmp_path / "a" / twin / "run.mcap"
    mtime, first = log.stat().st_mtime_ns, json.loads((log.parent / "result.json").read_text())
    lone = config("net=mlp", "setting=block:wrist_roll")  # what lrprl-train runs, in this process
    train_run(lone, tmp_path / "a" / twin)
    assert log.stat().st_mtime_ns == mtime  # found done, not retrained
    train_run(lone, tmp_path / "b" / twin)
    log_b = tmp_path / "b" / twin / "run.mcap"
    mtime_b = log_b.stat().st_mtime_ns
    cli(*pack, f"hydra.sweep.dir={tmp_path / 'b'}")
    assert log_b.stat().st_mtime_ns == mtime_b
    second = json.loads((log_b.parent / "result.json").read_text())
    assert second["config_hash"] == first["config_hash"] and curve(second) == curve(first)  # bit for bit
    assert (tmp_path / "b/fetch_reach/mlp/standard/seed0/result.json").is_file()

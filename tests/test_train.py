"""Real SAC training runs: files, resume after SIGKILL, determinism, divergence, bad overrides."""

import json
import signal
import time

import pytest
import torch
from helpers import TINY, config, train_cli, train_run

from lrprl.runs import checkpoint
from lrprl.runs.mcap_log import read_log
from lrprl.sac import train


@pytest.mark.parametrize("env, size", [("walker2d", 1), ("fetch_reach", 1), ("fetch_reach", 2)])
def test_a_short_gn_run_writes_all_files(tmp_path, env, size):
    """Alone, and as the first member of an ensemble of two."""
    results = train(
        config(f"env={env}", "net=gn"),
        {s: tmp_path if s == 0 else tmp_path / f"mate{s}" for s in range(size)},
    )
    result = results[0]
    assert result["status"] == "done" and result["frames"] == 400
    assert [e["frame"] for e in result["eval_curve"]] == [200, 400]
    on_disk = json.loads((tmp_path / "result.json").read_text())
    assert on_disk["final_performance"] == pytest.approx(sum(e["return"] for e in result["eval_curve"]) / 2)
    assert on_disk["config"]["env"]["name"] == env and len(on_disk["config_hash"]) == 16
    log = read_log(tmp_path / "run.mcap")
    assert log.complete and log.config["net"]["kind"] == "gn"
    for topic in ("/train", "/episode", "/eval", "/perf"):
        assert log.topic(topic), topic
    train_msg = log.topic("/train")[-1]
    assert {"loss_actor", "loss_qvalue", "loss_alpha", "alpha", "entropy"} <= set(train_msg)
    if env == "fetch_reach":
        assert "success" in log.topic("/eval")[0]
    assert checkpoint.latest(tmp_path / "checkpoints").name == f"{400:012d}"


def test_same_seed_same_result_and_a_done_run_is_not_retrained(tmp_path):
    cfg = config("env=fetch_reach", "net=mlp", "seed=3")
    a = train_run(cfg, tmp_path / "a")
    b = train_run(cfg, tmp_path / "b")
    cost = ("train_wall_s", "train_cpu_s")  # what the training cost: this machine's, this moment's
    assert {k: v for k, v in a.items() if k not in cost} == {k: v for k, v in b.items() if k not in cost}
    assert all(a[k] > 0 and b[k] > 0 for k in cost) and a["train_cpu_s"] < a["train_wall_s"] * 2 + 1
    other = train_run(config("env=fetch_reach", "net=mlp", "seed=4"), tmp_path / "c")
    assert other["eval_curve"] != a["eval_curve"]
    mtime = (tmp_path / "a" / "run.mcap").stat().st_mtime_ns
    assert train_run(cfg, tmp_path / "a") == a
    assert (tmp_path / "a" / "run.mcap").stat().st_mtime_ns == mtime


def test_sigkill_then_relaunch_finishes_with_a_continuous_log(tmp_path):
    overrides = [
        "env=fetch_reach",
        "net=mlp",
        "budget.total_frames=2000",
        "budget.checkpoint_every=300",
        "budget.eval_every=200",
    ]
    proc = train_cli(tmp_path, *overrides)
    deadline = time.time() + 120
    while time.time() < deadline:
        ckpt = checkpoint.latest(tmp_path / "checkpoints")
        if ckpt is not None and int(ckpt.name) >= 600:
            break
        time.sleep(0.1)
    time.sleep(0.7)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not (tmp_path / "result.json").exists()
    killed_at = int(checkpoint.latest(tmp_path / "checkpoints").name)
    assert killed_at < 2000
    truncated = read_log(tmp_path / "run.mcap")
    assert not truncated.complete and truncated.topic("/eval")  # recoverable up to the kill

    proc = train_cli(tmp_path, *overrides)
    out, _ = proc.communicate(timeout=300)
    assert proc.returncode == 0, out
    result = json.loads((tmp_path / "result.json").read_text())
    assert result["status"] == "done" and result["frames"] == 2000
    log = read_log(tmp_path / "run.mcap")
    assert log.complete, log.error
    eval_frames = [m["frame"] for m in log.topic("/eval")]
    assert eval_frames == list(range(200, 2001, 200))  # each evaluation exactly once
    assert [e["frame"] for e in result["eval_curve"]] == eval_frames
    episode_frames = [m["frame"] for m in log.topic("/episode")]
    assert episode_frames == sorted(episode_frames)
    (resume,) = log.topic("/resume")
    assert resume["frame"] == killed_at
    assert (tmp_path / ".hydra" / "config.yaml").exists()


@pytest.mark.parametrize("size", [1, 2])
def test_a_non_finite_loss_marks_the_run_diverged_and_keeps_the_last_checkpoint(tmp_path, monkeypatch, size):
    """The loss users train with turns NaN after the first checkpoint: alone, or for one member
    of two (its mate trains on, to the end)."""
    from lrprl.sac.loss import StackedSACLoss

    forward, calls = StackedSACLoss.forward, [0]

    def poisoned(self, td):
        out = forward(self, td)
        calls[0] += 1
        if calls[0] > 60 and self.size == size:  # after the first checkpoint (frame 200 + 12 updates)
            out["loss_qvalue"][0] = float("nan")  # member 0 (seed 0) only
        return out

    monkeypatch.setattr(StackedSACLoss, "forward", poisoned)
    cfg = config("env=fetch_reach", "net=mlp", "budget.checkpoint_every=300", "budget.total_frames=1000")
    dirs = {s: tmp_path / f"seed{s}" for s in range(size)}
    results = train(cfg, dirs)
    result = results[0]
    assert result["status"] == "diverged" and "non-finite" in result["error"]
    assert json.loads((dirs[0] / "result.json").read_text())["status"] == "diverged"
    ckpt = checkpoint.latest(dirs[0] / "checkpoints")
    state = torch.load(ckpt / "state.pt", weights_only=True)
    assert int(ckpt.name) == 300 and all(torch.isfinite(v).all() for v in state["sac"].values())
    assert read_log(dirs[0] / "run.mcap").complete
    if size == 2:
        assert results[1]["status"] == "done" and results[1]["frames"] == 1000


@pytest.mark.parametrize("size", [1, 2])
def test_a_corrupt_checkpoint_falls_back_to_the_previous_one_then_is_a_clear_error(tmp_path, size):
    cfg = config("env=fetch_reach", "net=mlp", "budget.total_frames=600")
    dirs = {s: tmp_path if s == 0 else tmp_path / f"mate{s}" for s in range(size)}
    done = train(cfg, dirs)[0]
    for d in dirs.values():
        (d / "result.json").unlink()
        newest, older = sorted((d / "checkpoints").glob("0*"), reverse=True)[:2]
        (newest / "state.pt").write_bytes(b"not a checkpoint")
    resumed = train(cfg, dirs)[0]  # from the older checkpoint, to the same end
    assert resumed["status"] == "done" and resumed["frames"] == 600
    assert [e["frame"] for e in resumed["eval_curve"]] == [e["frame"] for e in done["eval_curve"]]
    (resume,) = read_log(tmp_path / "run.mcap").topic("/resume")[-1:]
    assert resume["frame"] == int(older.name)
    (tmp_path / "result.json").unlink()
    for folder in (tmp_path / "checkpoints").glob("0*"):
        (folder / "state.pt").write_bytes(b"garbage")
    with pytest.raises(checkpoint.CheckpointError, match="unreadable"):
        train_run(cfg, tmp_path)
    assert json.loads((tmp_path / "result.json").read_text())["status"] == "failed"


@pytest.mark.parametrize(
    "override, message",
    [
        ("net.kind=transformer", "transformer"),
        ("ablation=occlude", "needs ablation.entities"),
        ("ablation=occlude ablation.entities=[tail]", "valid: shoulder_pan"),
        ("ablation=block ablation.joints=[goal]", "valid: shoulder_pan"),
        ("env.name=hopper3d", "valid envs"),
        ("budget.total_frames=lots", "total_frames"),
    ],
)
def test_bad_overrides_fail_before_training(tmp_path, override, message):
    proc = train_cli(tmp_path, *override.split())
    out, _ = proc.communicate(timeout=120)
    assert proc.returncode != 0 and message in out, out
    assert not (tmp_path / "run.mcap").exists()


def test_a_relaunch_of_a_done_run_answers_without_loading_torch(tmp_path):
    import subprocess
    import sys

    done = train_run(config("env=fetch_reach", "net=mlp"), tmp_path)
    argv = ["lrprl-train", *TINY, "env=fetch_reach", "net=mlp", f"hydra.run.dir={tmp_path}"]
    code = f"import sys; sys.argv = {argv!r}; from lrprl.apps.train import main; main(); print('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.splitlines()[-2:] == [
        f"done: 400 frames, final performance {done['final_performance']:.3f} -> {tmp_path}",
        "False",
    ]
    assert json.loads((tmp_path / "result.json").read_text()) == done  # untouched


def test_a_run_directory_never_mixes_two_configs(tmp_path):
    from lrprl.runs.run import RunDirConflict

    train_run(config("env=fetch_reach", "net=mlp"), tmp_path / "seed0")
    with pytest.raises(RunDirConflict, match="different config"):
        train_run(config("env=fetch_reach", "net=mlp", "sac.lr=0.001"), tmp_path / "seed0")
    with pytest.raises(RunDirConflict, match="different config"):  # as an ensemble member: no mate starts
        train(
            config("env=fetch_reach", "net=mlp", "sac.lr=0.001"),
            {1: tmp_path / "seed1", 0: tmp_path / "seed0"},
        )
    assert not (tmp_path / "seed1").exists()


def test_a_checkpoint_of_lrprl_0_1_is_a_clear_error_not_a_wrong_resume(tmp_path):
    cfg = config("env=fetch_reach", "net=mlp")
    train_run(cfg, tmp_path)
    (tmp_path / "result.json").unlink()
    newest = checkpoint.latest(tmp_path / "checkpoints")
    state = torch.load(newest / "state.pt", weights_only=True)
    loss = {f"actor_network_params.{k}": v for k, v in state["actor"].items()}  # SACLoss's naming
    old = {k: v for k, v in state.items() if k not in ("format", "sac", "actor")} | {"loss": loss}
    for folder in (tmp_path / "checkpoints").glob("0*"):
        torch.save(old, folder / "state.pt")  # the 0.1 layout: SACLoss's state_dict under "loss"
    with pytest.raises(checkpoint.CheckpointError, match="written by lrprl 0.1"):
        train_run(cfg, tmp_path)
    from lrprl.explain.relevance import load_policy
    from lrprl.runs.run import plain_config

    (tmp_path / "result.json").write_text(json.dumps({"status": "done", "config": plain_config(cfg)}))
    actor, _, _ = load_policy(tmp_path)  # a 0.1 run can still be explained (and rendered)
    assert all(torch.equal(v, state["actor"][k]) for k, v in actor.state_dict().items())


def test_a_run_without_evaluations_writes_strict_json(tmp_path):
    result = train_run(config("net=mlp", "budget.eval_every=0"), tmp_path)
    assert result["final_performance"] is None and result["eval_curve"] == []

    def no_constant(name):
        raise AssertionError(f"result.json holds a bare {name}: not JSON")

    written = json.loads((tmp_path / "result.json").read_text(), parse_constant=no_constant)
    assert written["final_performance"] is None and written["status"] == "done"

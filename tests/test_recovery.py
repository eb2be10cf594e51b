"""Failure and recovery: identical results after any kill, one trainer per run, config identity,
disk full, bad input as one clear line."""

import json
import shutil
import subprocess
import time

import pytest
import torch
from helpers import config, train_cli, train_run

from lrprl import checkpoint, run
from lrprl.mcap_log import McapWriter, read_log
from lrprl.sac import train

KILLS = [
    # (robot, frame of the last checkpoint before the kill, prune done?, ensemble size)
    ("fetch_reach", 200, True, 1),  # in the random phase (init_random_frames 500)
    ("walker2d", 600, True, 1),  # mid-episode on Walker2d, after updates began
    ("walker2d", 1000, False, 1),  # between writing the checkpoint and pruning the older ones
    ("walker2d", 600, True, 2),  # mid-episode, both members of an ensemble
]


def killed_copy(full, dest, at: int, pruned: bool):
    """The run directory as a SIGKILL right after checkpoint ``at`` leaves it: no result.json,
    checkpoints up to ``at`` (the newest two, or three before the prune), the log as it was."""
    shutil.copytree(full, dest, ignore=shutil.ignore_patterns("result.json", ".lock"))
    kept = sorted(p for p in (dest / "checkpoints").glob("0*") if int(p.name) <= at)
    for p in (dest / "checkpoints").glob("0*"):
        if p not in kept[-(2 if pruned else 3) :]:
            shutil.rmtree(p)
    latest = json.loads((dest / "checkpoints" / "latest.json").read_text())
    latest.update(frames=at, path=f"{at:012d}")
    (dest / "checkpoints" / "latest.json").write_text(json.dumps(latest))


@pytest.mark.parametrize("robot, at, pruned, size", KILLS)
def test_a_killed_run_resumes_to_exactly_the_uninterrupted_result(
    tmp_path, monkeypatch, robot, at, pruned, size
):
    monkeypatch.setattr(checkpoint, "KEEP", 100)  # keep every checkpoint of the reference run
    cfg = config(
        f"env={robot}",
        "net=mlp",
        "budget.total_frames=1200",
        "budget.init_random_frames=500",
        "budget.checkpoint_every=200",
        "budget.eval_every=300",
    )
    full = train(cfg, {s: tmp_path / f"full/seed{s}" for s in range(size)})
    state = torch.load(tmp_path / "full/seed0/checkpoints" / f"{at:012d}" / "state.pt", weights_only=True)
    if robot == "walker2d":
        assert state["carrier"]["step_count"].item() > 0  # the kill falls inside an episode
    for s in range(size):
        killed_copy(tmp_path / f"full/seed{s}", tmp_path / f"killed/seed{s}", at, pruned)
    monkeypatch.setattr(checkpoint, "KEEP", 2)
    resumed = train(cfg, {s: tmp_path / f"killed/seed{s}" for s in range(size)})
    for s in range(size):
        assert resumed[s]["eval_curve"] == full[s]["eval_curve"]
        assert resumed[s]["final_performance"] == full[s]["final_performance"]
        assert (resumed[s]["updates"], resumed[s]["episodes"]) == (full[s]["updates"], full[s]["episodes"])
        log = read_log(tmp_path / f"killed/seed{s}/run.mcap")
        assert log.complete and [m["frame"] for m in log.topic("/resume")] == [at]


def test_two_launches_at_once_one_trains_one_refuses(tmp_path):
    overrides = ["env=fetch_reach", "net=mlp", "budget.total_frames=1500"]
    first = train_cli(tmp_path, *overrides)
    deadline = time.time() + 120
    while not (tmp_path / "run.mcap").exists() and time.time() < deadline:
        time.sleep(0.05)
    second = train_cli(tmp_path, *overrides)
    out2, _ = second.communicate(timeout=120)
    out1, _ = first.communicate(timeout=300)
    assert first.returncode == 0, out1
    assert second.returncode == 1 and "is being trained by" in out2 and "Traceback" not in out2, out2
    assert out2.strip().splitlines()[-1].startswith("lrprl-train: ")
    result = json.loads((tmp_path / "result.json").read_text())
    assert result["status"] == "done" and result["frames"] == 1500
    log = read_log(tmp_path / "run.mcap")
    assert log.complete and not log.topic("/resume")  # one uninterrupted writer


def test_a_killed_run_refuses_another_config_and_a_failed_start_does_not(tmp_path, monkeypatch):
    cfg = config("env=fetch_reach", "net=mlp")
    train_run(cfg, tmp_path / "killed")
    (tmp_path / "killed" / "result.json").unlink()  # as a kill after the last checkpoint leaves it
    mtime = (tmp_path / "killed" / "run.mcap").stat().st_mtime_ns
    with pytest.raises(run.RunDirConflict, match="checkpoints of a run with a different config"):
        train_run(config("env=fetch_reach", "net=mlp", "sac.lr=0.01", "sac.gamma=0.5"), tmp_path / "killed")
    assert not (tmp_path / "killed" / "result.json").exists()
    assert (tmp_path / "killed" / "run.mcap").stat().st_mtime_ns == mtime

    import lrprl.sac.member

    def broken(*args):
        raise RuntimeError("out of memory")

    monkeypatch.setattr(lrprl.sac.member, "build_actor_critic", broken)
    with pytest.raises(RuntimeError):
        train_run(cfg, tmp_path / "early")
    assert run.read_result(tmp_path / "early")["status"] == "failed"
    monkeypatch.undo()
    fixed = train_run(config("env=fetch_reach", "net=mlp", "sac.lr=0.001"), tmp_path / "early")
    assert fixed["status"] == "done"


FULL_DISK = {
    "OSError": OSError(28, "No space left on device"),
    # what torch.save's zip writer raises on a full disk
    "RuntimeError": RuntimeError("[enforce fail at inline_container.cc:664] . unexpected pos 64 vs 0"),
}


@pytest.mark.parametrize("size", [1, 2])
@pytest.mark.parametrize("error", FULL_DISK)
def test_a_full_disk_cleans_up_and_keeps_the_last_good_checkpoint(tmp_path, monkeypatch, error, size):
    save, calls = torch.save, [0]

    def full_disk(obj, f, *args, **kwargs):
        if str(f).endswith("state.pt"):
            calls[0] += 1
            if calls[0] == size + 1:  # the second checkpoint of the first member
                raise FULL_DISK[error]
        return save(obj, f, *args, **kwargs)

    cfg = config("env=fetch_reach", "net=mlp", "budget.checkpoint_every=100")
    dirs = {s: tmp_path / f"seed{s}" for s in range(size)}
    monkeypatch.setattr(torch, "save", full_disk)
    with pytest.raises(
        checkpoint.CheckpointError, match="at frame 200 .*last good checkpoint is .*000000000100"
    ):
        train(cfg, dirs)
    for d in dirs.values():
        ckpts = d / "checkpoints"
        assert not list(ckpts.glob(".tmp-*")) and checkpoint.latest(ckpts).name == f"{100:012d}"
        checkpoint.load_state(checkpoint.latest(ckpts))
        result = run.read_result(d)
        assert result["status"] == "failed" and "could not write the checkpoint" in result["error"]
    monkeypatch.undo()
    assert all(r["status"] == "done" for r in train(cfg, dirs).values())  # resumable


BIN = __import__("os").path.dirname(__import__("sys").executable)


@pytest.mark.parametrize(
    "app, args, message",
    [
        ("lrprl-train", ["budget.total_frames=0"], "budget.total_frames must be >= 1"),
        ("lrprl-train", ["device=tpu"], "unknown device 'tpu'"),
        ("lrprl-train", ["device=cuda:7"], "not available here"),
        ("lrprl-train", ["sac.batch_size=0"], "sac.batch_size must be >= 1"),
        ("lrprl-explain", [], "usage: lrprl-explain runs=[DIR,...]"),
        ("lrprl-explain", ["runs=[{tmp}/nowhere]"], "no such run or sweep directory"),
        ("lrprl-report", [], "usage: lrprl-report sweeps=[DIR,...]"),
        ("lrprl-report", ["sweeps=[{tmp}/nowhere]"], "no such sweep directory"),
        ("lrprl-report", ["sweeps=[{tmp}/empty]"], "no runs under"),
        (
            "lrprl-explain",
            ["runs=[{tmp}/empty]", "out={tmp}/afile/explained"],
            "afile is a file, not a directory",
        ),
        (
            "lrprl-report",
            ["sweeps=[{tmp}/empty]", "out={tmp}/afile/report"],
            "afile is a file, not a directory",
        ),
        ("lrprl-inspect", ["{tmp}/afile", "--csv", "{tmp}/nowhere/eval.csv"], "no such directory"),
        (
            "lrprl-report",
            ["sweeps=[{tmp}/empty]", "alpha=1.5"],
            "alpha=1.5: the significance level must be in (0, 1)",
        ),
    ],
)
def test_bad_input_is_one_line_and_creates_nothing(tmp_path, app, args, message):
    (tmp_path / "empty").mkdir()
    with McapWriter(tmp_path / "afile", {}) as log:  # a real log: a file, where a directory is wanted
        log.log("/eval", {"frame": 1})
    before = sorted(tmp_path.rglob("*"))
    cmd = [f"{BIN}/{app}", *[a.format(tmp=tmp_path) for a in args]]
    if app == "lrprl-train":
        cmd += ["budget=smoke", "progress=false", f"hydra.run.dir={tmp_path}/run"]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert out.returncode == (2 if app == "lrprl-inspect" else 1), out.stdout + out.stderr
    lines = out.stderr.strip().splitlines()
    assert lines[-1] == f"{app}: " + lines[-1].split(": ", 1)[1] and message in lines[-1], out.stderr
    assert "Traceback" not in out.stderr
    # only Hydra's own record of a training job (its folder, .hydra/, train.log): no run files
    hydra_own = {tmp_path / "run", tmp_path / "run" / "train.log"}
    created = {p for p in tmp_path.rglob("*") if p not in before and ".hydra" not in p.parts}
    assert created <= (hydra_own if app == "lrprl-train" else set()), created


def test_a_relevance_file_of_another_robot_is_refused(tmp_path):
    sweep = tmp_path / "sweep"
    train_run(config("env=fetch_reach", "net=mlp"), sweep / "fetch_reach/mlp/standard/seed0")
    other = tmp_path / "relevance.json"
    other.write_text(json.dumps({"env": "walker2d", "actions": [], "entities": []}))
    out = subprocess.run(
        [f"{BIN}/lrprl-report", f"sweeps=[{sweep}]", f"relevance={other}", f"out={tmp_path}/report"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 1 and "explains walker2d, but the sweeps hold fetch_reach" in out.stderr
    assert not (tmp_path / "report").exists()


def test_a_refused_relaunch_leaves_the_report_counting_the_run_it_refused_to_touch(tmp_path):
    from lrprl.analysis.collect import collect

    run_dir = tmp_path / "sweep" / "fetch_reach/mlp/standard/seed0"
    out, _ = train_cli(run_dir, "env=fetch_reach", "net=mlp").communicate(timeout=300)
    refused = train_cli(run_dir, "env=fetch_reach", "net=mlp", "sac.lr=0.01")
    out, _ = refused.communicate(timeout=300)
    assert refused.returncode == 1 and "different config" in out.strip().splitlines()[-1], out
    (row,) = collect([tmp_path / "sweep"])
    assert row["status"] == "done" and row["error"] is None, row

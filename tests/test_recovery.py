"""Failure and recovery: identical results after any kill, one trainer per run, config identity,
disk full, bad input as one clear line."""

import json
import os
import shutil
import subprocess
import time
from pathlib import Path

import pytest
import torch
from helpers import config, run_app, train_cli, train_run

from lrprl.runs import checkpoint, run
from lrprl.runs.mcap_log import McapWriter, read_log
from lrprl.sac import train

KILLS = [
    # (robot, frame of the last checkpoint before the kill, prune done?, ensemble size)
    ("fetch_reach", 200, True, 1),  # in the random phase (init_random_frames 500)
    ("fetch_reach", 1200, False, 1),  # after the final checkpoint, before its prune and actor.pt
    ("walker2d", 600, True, 1),  # mid-episode on Walker2d, after updates began
    ("walker2d", 1000, False, 1),  # between writing the checkpoint and pruning the older ones
    ("walker2d", 600, True, 2),  # mid-episode, both members of an ensemble
]


def killed_copy(full, dest, at: int, pruned: bool):
    """The run directory as a SIGKILL right after checkpoint ``at`` leaves it: no result.json,
    checkpoints up to ``at`` (the newest two, or three before the prune), the log as it was."""
    shutil.copytree(
        full, dest, ignore=shutil.ignore_patterns("result.json", ".lock", "actor.pt", "critic.pt")
    )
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
        killed, uninterrupted = tmp_path / f"killed/seed{s}", tmp_path / f"full/seed{s}"
        for kept in ("actor.pt", "critic.pt"):
            assert (killed / kept).read_bytes() == (uninterrupted / kept).read_bytes(), kept
        assert len(list((killed / "checkpoints").glob("0*"))) == checkpoint.KEEP
    # the training's cost sums its parts: the checkpoint's so far (result.json rounds to 0.1 s),
    # then the resumed part's (none where the kill came after the last checkpoint)
    for key in ("cpu_s", "wall_s"):
        before = round(state["progress"][key], 1)
        assert before > 0 and resumed[0][f"train_{key}"] >= before + (0.1 if at < 1200 else 0)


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

    def broken(*args, **kwargs):
        raise RuntimeError("out of memory")

    monkeypatch.setattr(lrprl.sac.member, "build_actor_critic", broken)
    with pytest.raises(RuntimeError):
        train_run(cfg, tmp_path / "early")
    assert run.read_result(tmp_path / "early")["status"] == "failed"
    monkeypatch.undo()
    fixed = train_run(config("env=fetch_reach", "net=mlp", "sac.lr=0.001"), tmp_path / "early")
    assert fixed["status"] == "done"


@pytest.fixture
def small_disk(tmp_path):
    """A real 320 KiB filesystem (tmpfs, mounted as root): room for two small checkpoints, not a
    third beside them; ``remount(size)`` grows it."""
    disk = tmp_path / "disk"
    disk.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=320k", "tmpfs", str(disk)]).returncode:
        pytest.skip("mounting a tmpfs needs root")

    def remount(size: str):
        subprocess.run(["mount", "-o", f"remount,size={size}", str(disk)], check=True)

    yield disk, remount
    subprocess.run(["umount", "-l", str(disk)])


@pytest.mark.parametrize("size", [1, 2])
def test_a_full_disk_says_so_cleans_up_and_keeps_the_last_good_checkpoint(small_disk, size):
    disk, remount = small_disk
    cfg = config(
        "env=fetch_reach",
        "net=mlp",
        "sac.buffer_size=1000",
        "budget.checkpoint_every=100",
        "budget.total_frames=1000",
    )
    dirs = {s: disk / f"seed{s}" for s in range(size)}
    with pytest.raises(checkpoint.CheckpointError, match="the disk is full: .* MiB free") as failed:
        train(cfg, dirs)
    assert "last good checkpoint is " in str(failed.value) and "is none" not in str(failed.value)
    for d in dirs.values():
        ckpts = d / "checkpoints"
        assert not list(ckpts.glob(".tmp-*"))
        checkpoint.load_state(checkpoint.latest(ckpts))  # the last good one is intact
        # (result.json says failed where the disk still had room for it; a full one keeps the old)
    remount("16m")
    assert all(r["status"] == "done" for r in train(cfg, dirs).values())  # resumable once there is room


BIN = __import__("os").path.dirname(__import__("sys").executable)


AGENT = Path(__file__).resolve().parents[1] / "docs/results/fetch_reach_recipe/gn/seed0"
BAD_ROBOTS = {  # user robot modules that fail: as they import, and as their env is built
    "badsyntax.py": "def broken(:\n",
    "lostmodel.py": (
        "import gymnasium as gym\nfrom gymnasium.envs.mujoco.mujoco_env import MujocoEnv\n\n"
        "class Lost(MujocoEnv):\n    def __init__(self, **kw):\n"
        "        super().__init__('/nowhere/lost.xml', 5, observation_space=None, **kw)\n\n"
        "gym.register('Lost-v0', entry_point=Lost)\n"
    ),
}


def agent(folder, status="done", policy: bytes | None = None):
    """A done run as a committed study ships it (result.json + actor.pt), ``status`` and the
    policy file's bytes replaced where given."""
    folder.mkdir(parents=True)
    result = json.loads((AGENT / "result.json").read_text()) | {"status": status}
    (folder / "result.json").write_text(json.dumps(result))
    (folder / "actor.pt").write_bytes((AGENT / "actor.pt").read_bytes() if policy is None else policy)


@pytest.mark.parametrize(
    "app, args, message",
    [
        ("lrprl-train", ["budget.total_frames=0"], "budget.total_frames must be >= 1"),
        ("lrprl-train", ["device=tpu"], "unknown device 'tpu'"),
        ("lrprl-train", ["device=cuda:7"], "not available here"),
        ("lrprl-train", ["sac.batch_size=0"], "sac.batch_size must be >= 1"),
        (
            "lrprl-train",
            ["+sac.alpha_inti=0.05"],
            "unknown key sac.alpha_inti: nothing reads it; did you mean sac.alpha_init?",
        ),
        ("lrprl-train", ["+lr=0.01"], "unknown key lr: nothing reads it"),
        (
            "lrprl-train",
            ["hydra.run.dir={tmp}/afile/run"],
            "hydra.run.dir={tmp}/afile/run: {tmp}/afile is a file",
        ),
        (
            "lrprl-train",
            ["-m", "hydra.sweep.dir={tmp}/afile/sweep", "seed=0,1"],
            "afile is a file, not a directory; no job was started",
        ),
        ("lrprl-train", ["-m", "hydra/launcher=slurm", "seed=0,1"], "hydra/launcher=slurm: no"),
        ("lrprl-train", ["env=gym", "env.name=badsyntax:Bad-v0"], "cannot import 'badsyntax' (SyntaxError"),
        (
            "lrprl-train",
            ["env=gym", "env.name=lostmodel:Lost-v0"],
            "cannot be built: OSError: File /nowhere/lost.xml does not exist",
        ),
        ("lrprl-explain", [], "usage: lrprl-explain runs=[DIR,...]"),
        (
            "lrprl-explain",
            ["+episods=3", "runs=[{tmp}/empty]"],
            "unknown key episods: nothing reads it; did you mean episodes?",
        ),
        ("lrprl-explain", ["runs=[{tmp}/nowhere]"], "no such run or sweep directory"),
        ("lrprl-explain", ["runs=[{tmp}/emptypolicy]", "out={tmp}/ex"], "actor.pt is unreadable (empty)"),
        (
            "lrprl-explain",
            ["runs=[{tmp}/cutpolicy]", "out={tmp}/ex"],
            "actor.pt is unreadable (1000 bytes: truncated",
        ),
        ("lrprl-explain", ["runs=[{tmp}/empty]", "episodes=0"], "episodes=0: must be at least 1"),
        ("lrprl-explain", ["runs=[{tmp}/noconfig]", "out={tmp}/ex"], "result.json has no config"),
        ("lrprl-explain", ["agents=[{tmp}/afile]", "out={tmp}/ex"], "robot=<name>"),
        ("lrprl-explain", ["agents=[{tmp}/model.zip]", "robot=walker2d", "out={tmp}/ex"], "not a zip file"),
        ("lrprl-explain", ["agents=[nomodule]", "robot=walker2d", "out={tmp}/ex"], "package.module:factory"),
        ("lrprl-video", ["agent={tmp}/model.zip", "robot=walker2d"], "not a zip file"),
        ("lrprl-faithfulness", [], "usage: lrprl-faithfulness runs=[DIR,...]"),
        ("lrprl-faithfulness", ["runs=[{tmp}/emptypolicy]", "out={tmp}/f"], "actor.pt is unreadable (empty)"),
        ("lrprl-faithfulness", ["runs=[{tmp}/stopped]", "out={tmp}/f"], "status terminated"),
        ("lrprl-faithfulness", ["runs=[{tmp}/empty]", "episodes=0"], "episodes=0: must be at least 1"),
        ("lrprl-video", ["run={tmp}/emptypolicy", "out={tmp}/video"], "actor.pt is unreadable (empty)"),
        ("lrprl-video", ["run={tmp}/stopped", "out={tmp}/video"], "the run is terminated, not done"),
        ("lrprl-report", [], "usage: lrprl-report sweeps=[DIR,...]"),
        ("lrprl-report", ["sweeps=[{tmp}/nowhere]"], "no such sweep directory"),
        ("lrprl-report", ["sweeps=[{tmp}/empty]"], "no runs under"),
        ("lrprl-report", ["sweeps=[{tmp}/broken]", "out={tmp}/report"], "no run is done (1 unreadable"),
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
    for name, source in BAD_ROBOTS.items():
        (tmp_path / name).write_text(source)
    agent(tmp_path / "emptypolicy", policy=b"")
    agent(tmp_path / "cutpolicy", policy=(AGENT / "actor.pt").read_bytes()[:1000])
    agent(tmp_path / "stopped", status="terminated")
    (tmp_path / "broken/fetch_reach/mlp/standard/seed0").mkdir(parents=True)
    (tmp_path / "broken/fetch_reach/mlp/standard/seed0/result.json").write_text('{"status": "do')
    (tmp_path / "noconfig").mkdir()
    (tmp_path / "noconfig/result.json").write_text('{"status": "done"}')  # valid JSON, not lrprl-train's
    (tmp_path / "model.zip").write_text("not a model")
    before = sorted(tmp_path.rglob("*"))
    cmd = [f"{BIN}/{app}", *[a.format(tmp=tmp_path) for a in args]]
    if app == "lrprl-train" and not any(a.startswith("hydra.") for a in args):
        cmd += ["budget=smoke", "progress=false", f"hydra.run.dir={tmp_path}/run"]
    env = os.environ | {"PYTHONPATH": os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")])}
    env |= {"SLURM_CONF": str(tmp_path / "nowhere" / "slurm.conf")}  # no cluster, even beside the tests' own
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=120, cwd=tmp_path, env=env)
    assert out.returncode == (2 if app == "lrprl-inspect" else 1), out.stdout + out.stderr
    lines = out.stderr.strip().splitlines()
    assert lines[-1].split(": ", 1)[0] in (app, "lrprl"), out.stderr
    assert message.format(tmp=tmp_path) in lines[-1], out.stderr
    assert "Traceback" not in out.stderr
    assert sorted(tmp_path.rglob("*")) == before  # nothing written, not even Hydra's own record


@pytest.mark.parametrize(
    "app, args, message",
    [
        ("lrprl-train", ["init_from={tmp}/nowhere"], "no trained run there"),
        (
            "lrprl-train",
            ["net=mlp", "env.gravity_compensation=true", f"init_from={AGENT}"],
            "its net differs (net.kind",
        ),
        ("lrprl-video", [f"run={AGENT}", "action=tail"], "unknown action 'tail'; valid: all, shoulder_pan"),
        ("lrprl-explain", ["runs=[{tmp}/cut]"], "every checkpoint's state.pt is unreadable"),
        ("lrprl-train", ["hydra.run.dir={tmp}/locked"], "is being trained by"),
    ],
)
def test_refusals_that_need_no_torch_come_before_it_loads(tmp_path, app, args, message):
    """Each in one line, nothing written, with a ``torch`` on the path that fails to import: the
    answer cannot have waited for torch (5–7 s here), MuJoCo's model at most."""
    fake = tmp_path / "notorch" / "torch"
    fake.mkdir(parents=True)
    (fake / "__init__.py").write_text("raise ImportError('torch was imported')\n")
    agent(tmp_path / "cut")
    (tmp_path / "cut" / "checkpoints" / "000000000400").mkdir(parents=True)
    (tmp_path / "cut" / "checkpoints" / "000000000400" / "state.pt").write_bytes(b"PK\x03\x04cut")
    (tmp_path / "locked").mkdir()
    cmd = [f"{BIN}/{app}", *[a.format(tmp=tmp_path) for a in args]]
    if app == "lrprl-train":
        cmd += ["env=fetch_reach", "budget=smoke", "progress=false"]
        cmd += [] if any(a.startswith("hydra.") for a in args) else [f"hydra.run.dir={tmp_path}/run"]
        cmd += [] if any(a.startswith("net=") for a in args) else ["net=gn"]
    env = os.environ | {
        "PYTHONPATH": os.pathsep.join([str(tmp_path / "notorch"), os.environ.get("PYTHONPATH", "")])
    }
    with run.lock(tmp_path / "locked"):  # a live trainer's lock
        before = sorted(tmp_path.rglob("*"))
        out = subprocess.run(cmd, capture_output=True, text=True, timeout=120, cwd=tmp_path, env=env)
    assert out.returncode == 1, out.stdout + out.stderr
    last = out.stderr.strip().splitlines()[-1]
    assert last.split(": ", 1)[0] == app and message in last, out.stderr
    assert sorted(tmp_path.rglob("*")) == before  # nothing written, not even Hydra's own record


def test_a_relevance_file_of_another_robot_is_refused(tmp_path):
    sweep = tmp_path / "sweep"
    train_run(config("env=fetch_reach", "net=mlp"), sweep / "fetch_reach/mlp/standard/seed0")
    other = tmp_path / "relevance.json"
    other.write_text(json.dumps({"env": "walker2d", "actions": [], "entities": []}))
    out = run_app("lrprl-report", f"sweeps=[{sweep}]", f"relevance={other}", f"out={tmp_path}/report")
    assert out.returncode == 1 and "explains walker2d, but the sweeps hold fetch_reach" in out.stderr
    assert not (tmp_path / "report").exists()


def test_a_refused_relaunch_leaves_the_report_counting_the_run_it_refused_to_touch(tmp_path):
    from lrprl.analysis.collect import collect

    run_dir = tmp_path / "sweep" / "fetch_reach/mlp/standard/seed0"
    out, _ = train_cli(run_dir, "env=fetch_reach", "net=mlp").communicate(timeout=300)
    files = {p: p.read_bytes() for p in run_dir.rglob("*") if p.is_file()}
    refused = train_cli(run_dir, "env=fetch_reach", "net=mlp", "sac.lr=0.01")
    out, _ = refused.communicate(timeout=300)
    assert refused.returncode == 1 and "different config" in out.strip().splitlines()[-1], out
    assert {p: p.read_bytes() for p in run_dir.rglob("*") if p.is_file()} == files  # .hydra/ too
    (row,) = collect([tmp_path / "sweep"])
    assert row["status"] == "done" and row["error"] is None, row


def test_a_resumed_run_says_it_is_running_until_it_ends(tmp_path, monkeypatch):
    """A stopped run's result.json (here: terminated) is its last stop's; once relaunched and
    training again it says ``running`` (lrprl-report shows it so), then its end's status."""
    import lrprl.sac.loop

    cfg = config("env=fetch_reach", "net=mlp")
    train_run(cfg, tmp_path)
    stopped = json.loads((tmp_path / "result.json").read_text()) | {
        "status": "terminated",
        "error": "SIGTERM",
    }
    (tmp_path / "result.json").write_text(json.dumps(stopped))
    seen, together = [], lrprl.sac.loop.train_together

    def spy(members, *args, **kwargs):
        seen.append(json.loads((tmp_path / "result.json").read_text()))
        return together(members, *args, **kwargs)

    monkeypatch.setattr(lrprl.sac.loop, "train_together", spy)
    done = train_run(cfg, tmp_path)
    assert [s["status"] for s in seen] == ["running"] and "error" not in seen[0]
    assert seen[0]["frames"] == stopped["frames"] and done["status"] == "done"

"""Real Hydra multiruns through the joblib and submitit-local launchers, failures and re-runs,
and the report built from them."""

import json
import os

import pytest
from helpers import TINY, assert_png_shows, run_app

from lrprl.analysis.figures import evaluation_figure
from lrprl.runs.mcap_log import read_log

SWEEP = [*TINY, "net=mlp", "env=fetch_reach"]


def multirun(sweep_dir, *overrides, timeout=600):
    return run_app("lrprl-train", "-m", *SWEEP, *overrides, f"hydra.sweep.dir={sweep_dir}", timeout=timeout)


def results(sweep_dir):
    return {
        str(p.parent.relative_to(sweep_dir)): json.loads(p.read_text())
        for p in sweep_dir.rglob("result.json")
    }


def report(sweep_dir, out, *extra):
    return run_app("lrprl-report", f"sweeps=[{sweep_dir}]", f"out={out}", *extra)


def test_joblib_sweep_report_and_a_second_launch_that_runs_nothing(tmp_path):
    sweep = tmp_path / "sweep"
    first = multirun(
        sweep, "hydra/launcher=local", "seed=0,1", "setting=standard,occlude:goal,block:elbow_flex"
    )
    assert first.returncode == 0, first.stderr[-3000:]
    done = results(sweep)
    assert len(done) == 6 and all(r["status"] == "done" for r in done.values())
    assert "fetch_reach/mlp/occlude-goal/seed1" in done
    assert done["fetch_reach/mlp/occlude-goal/seed1"]["config"]["setting"] == "occlude:goal"
    mtimes = {p: p.stat().st_mtime_ns for p in sweep.rglob("run.mcap")}

    second = multirun(
        sweep, "hydra/launcher=local", "seed=0,1", "setting=standard,occlude:goal,block:elbow_flex"
    )
    assert second.returncode == 0
    assert {p: p.stat().st_mtime_ns for p in sweep.rglob("run.mcap")} == mtimes  # nothing retrained
    assert results(sweep) == done

    # a job killed after its last checkpoint (no result.json) is resumed, the others skipped
    killed = sweep / "fetch_reach/mlp/block-lock-elbow_flex/seed0"
    (killed / "result.json").unlink()
    third = multirun(
        sweep, "hydra/launcher=local", "seed=0,1", "setting=standard,occlude:goal,block:elbow_flex"
    )
    assert third.returncode == 0
    assert json.loads((killed / "result.json").read_text())["status"] == "done"
    assert read_log(killed / "run.mcap").topic("/resume")

    out = tmp_path / "report"
    rep = report(sweep, out)
    assert rep.returncode == 0, rep.stderr[-3000:]
    rows = (out / "runs.csv").read_text().splitlines()
    assert len(rows) == 7 and rows[0].startswith("run_dir,env,net,setting")
    md = (out / "report.md").read_text()
    assert "| standard | 2 |" in md and "occlude:goal" in md and "block:elbow_flex" in md
    summary = json.loads((out / "report.json").read_text())["fetch_reach_mlp"]["summary"]
    assert_png_shows(out / "evaluation_fetch_reach_mlp.png",
                     lambda p: evaluation_figure(summary, None, p, "fetch_reach (MLP agents)"), "the evaluation")  # fmt: skip
    assert summary["settings"]["standard"]["normalised"] == pytest.approx(1.0)
    assert set(summary["tests"]) == {"occlude", "block"}


def test_submitit_local_launcher_runs_the_slurm_code_path_one_job_per_setting(tmp_path):
    """submitit's local executor (the code path of ``hydra/launcher=slurm``), with the seeds of
    each setting packed into one job (``ensemble.size``): 2 jobs of 2 runs each."""
    sweep = tmp_path / "sweep"
    proc = multirun(
        sweep,
        "hydra/launcher=submitit_local_preset",
        "ensemble.size=2",
        "seed=0",
        "setting=standard,block:wrist_roll",
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    done = results(sweep)
    assert sorted(done) == [
        f"fetch_reach/mlp/{tag}/seed{s}" for tag in ("block-lock-wrist_roll", "standard") for s in (0, 1)
    ]
    assert all(r["status"] == "done" for r in done.values())
    # submitit's job folders: one job per setting
    assert len(list(sweep.glob(".submitit/*/*_result.pkl"))) == 2


def test_a_failing_job_does_not_stop_the_others_or_the_report(tmp_path):
    sweep = tmp_path / "sweep"
    # seed 0's jobs find only unreadable checkpoints (they fail while training); seed 1's train
    for tag in ("standard", "occlude-goal"):
        broken = sweep / f"fetch_reach/mlp/{tag}/seed0/checkpoints/{100:012d}"
        broken.mkdir(parents=True)
        (broken / "state.pt").write_bytes(b"garbage")
    proc = multirun(sweep, "seed=0,1", "setting=standard,occlude:goal")
    assert proc.returncode != 0  # Hydra reports the failure after running every job
    runs = results(sweep)
    assert sorted((r["config"]["seed"], r["status"]) for r in runs.values()) == [
        (0, "failed"),
        (0, "failed"),
        (1, "done"),
        (1, "done"),
    ]
    out = tmp_path / "report"
    rep = report(sweep, out)
    assert rep.returncode == 0, rep.stderr[-3000:]
    md = (out / "report.md").read_text()
    assert "Runs not in the statistics" in md and md.count("**failed**") == 2
    assert "occlude:goal seed 0: **failed**" in md and "standard seed 0: **failed**" in md


def test_a_bad_entity_name_fails_before_any_job_starts(tmp_path):
    sweep = tmp_path / "sweep"
    proc = multirun(sweep, "seed=0,1", "setting=standard,occlude:tail,block:gripper")
    assert proc.returncode != 0
    err = proc.stdout + proc.stderr
    assert "no job was started" in err and "'tail'" in err and "'gripper'" in err
    assert "valid: shoulder_pan" in err
    assert not list(sweep.rglob("result.json")) and not list(sweep.rglob("run.mcap"))


def test_torch_threads_per_job_follow_the_launcher(monkeypatch):
    from omegaconf import OmegaConf

    from lrprl.apps.train import threads_per_job

    monkeypatch.setattr(os, "cpu_count", lambda: 8)
    assert threads_per_job(OmegaConf.create({"launcher": {"n_jobs": 2}})) == 4
    assert threads_per_job(OmegaConf.create({"launcher": {"n_jobs": 16}})) == 1
    assert threads_per_job(OmegaConf.create({"launcher": {"n_jobs": -1}})) == 1  # joblib: all cores
    assert threads_per_job(OmegaConf.create({"launcher": {"cpus_per_task": 3}})) == 3
    assert threads_per_job(OmegaConf.create({"launcher": {}})) == 0

"""Sweeps on a real SLURM cluster (tests/slurm/cluster.sh: slurmctld, slurmd, slurmdbd + MariaDB,
munge on this machine): submit, preempt, requeue, reach the time limit, cancel, resume bit for bit.

They run where the cluster can start: as root with SLURM installed, or with ``LRPRL_SLURM=install``
(what ``.ci/run`` sets), which lets the cluster script install Debian's packages. Elsewhere they skip
with the reason; ``LRPRL_SLURM=required`` turns a skip into a failure.
"""

import contextlib
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from helpers import TINY, App, run_app

pytestmark = [pytest.mark.slurm, pytest.mark.xdist_group("slurm")]  # one worker: one cluster

CLUSTER = Path(__file__).parent / "slurm" / "cluster.sh"
SWEEP = [*TINY, "net=mlp", "env=fetch_reach", "env.gravity_compensation=true"]
SLURM = ["hydra/launcher=slurm", "hydra.launcher.cpus_per_task=1"]
# Every interrupted job is stopped (SIGSTOP) once it has checkpointed, then interrupted — cancelled,
# warned (USR2), requeued, or its time limit cut — and slurmstepd continues it with the signal (as
# it does a suspended job's), so that a job need not still be training when the interruption
# reaches it: the runs are as short as a checkpoint and a resume need. Reaching the time limit:
# SLURM warns (USR2) once the time left is under `signal_delay_s`, at its next limit check (every
# 30 s, hard-coded in slurmctld); the test cuts the limit to 2 minutes past the job's run time so
# far (60-120 s left, under the 150 s lead: the warning is due at the next check, and leaves the
# job a minute to checkpoint), and gives it back once the job is requeued. (Training through the
# waits took 2000 frames per run, and 16000 for the time limit.)
SHORT = ["budget.total_frames=1000", "budget.eval_every=500", "budget.checkpoint_every=250"]


def _why_not() -> str:
    if sys.platform != "linux" or os.geteuid() != 0:
        return "the local SLURM cluster needs root on Linux (slurmd starts jobs as their users)"
    if not shutil.which("sbatch") and os.environ.get("LRPRL_SLURM") not in ("install", "required"):
        return "SLURM is not installed (tests/slurm/cluster.sh up DIR installs it; or LRPRL_SLURM=install)"
    if not shutil.which("sbatch") and not shutil.which("apt-get"):
        return "SLURM is not installed and there is no apt-get to install it"
    return ""


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    why = _why_not()
    if why:
        (pytest.fail if os.environ.get("LRPRL_SLURM") == "required" else pytest.skip)(why)
    home = tmp_path_factory.mktemp("slurm")
    env = os.environ | {"SLURM_CPUS": "4"}
    up = subprocess.run(["bash", CLUSTER, "up", home], capture_output=True, text=True, timeout=600, env=env)
    if up.returncode:
        logs = "".join(p.read_text()[-1500:] for p in sorted((home / "log").glob("*")) if p.is_file())
        pytest.fail(f"the cluster did not start: {up.stderr[-2000:]}\n{logs}")
    yield os.environ | {"SLURM_CONF": str(home / "slurm.conf")}
    subprocess.run(["bash", CLUSTER, "down", home], timeout=120)


def launch(env, sweep_dir, *overrides) -> App:
    return App("lrprl-train", "-m", *SWEEP, *SLURM, *overrides, f"hydra.sweep.dir={sweep_dir}", env=env)


def reference(run_dir, *overrides) -> App:
    """The same run trained here, uninterrupted (``lrprl-train``, one thread, as the jobs)."""
    return App("lrprl-train", *SWEEP, *overrides, f"hydra.run.dir={run_dir}")


def finish(proc, timeout=400) -> str:
    out, _ = proc.communicate(timeout=timeout)
    return out


def slurm(env, *cmd) -> str:
    return subprocess.run(cmd, capture_output=True, text=True, timeout=30, env=env, check=True).stdout


def result(run_dir) -> dict:
    return json.loads((Path(run_dir) / "result.json").read_text())


def checkpointed(sweep, index: int, run_dir) -> str | None:
    """The array task ``<array>_<index>`` of the sweep (Hydra's job ``index``; a sweep of one job
    is a plain job) once it has written its first checkpoint of ``run_dir``; else None."""
    tasks = list(sweep.glob(f".submitit/*_{index}")) or [
        t for t in sweep.glob(".submitit/*") if "_" not in t.name
    ]
    return tasks[0].name if tasks and list((Path(run_dir) / "checkpoints").glob("0*")) else None


def requeued(sweep, timeout=120):
    """Wait until a job of the sweep has been requeued by submitit (its log says so)."""
    deadline = time.time() + timeout
    while not any("Requeued job" in p.read_text() for p in sweep.glob(".submitit/*/*_log.out")):
        assert time.time() < deadline, f"no job of {sweep} requeued within {timeout}s"
        time.sleep(0.2)


def job_python(job: str) -> int:
    """The PID of the job's Python (submitit's ``_submit``, not srun): the array task ``<array>_<index>``
    (its SLURM_ARRAY_JOB_ID and SLURM_ARRAY_TASK_ID) or the plain job (its SLURM_JOB_ID)."""
    array, _, index = job.partition("_")
    mine = (
        {f"SLURM_ARRAY_JOB_ID={array}", f"SLURM_ARRAY_TASK_ID={index}"} if index else {f"SLURM_JOB_ID={job}"}
    )
    for proc in Path("/proc").iterdir():
        try:
            argv = (proc / "cmdline").read_bytes().decode().split("\0")
            if "submitit.core._submit" in argv and Path(argv[0]).name.startswith("python"):
                if mine <= set((proc / "environ").read_bytes().decode().split("\0")):
                    return int(proc.name)
        except (OSError, ValueError):  # (not a process, or it ended)
            continue
    raise AssertionError(f"job {job}'s Python is not running")


def _status(pid: int) -> tuple[str, str]:
    """The process's state letter (``T``: stopped; ``X``: ended) and its /proc status."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except FileNotFoundError:
        return "X", ""
    return re.search(r"State:\s*([A-Z])", status).group(1), status


@contextlib.contextmanager
def stopped(job: str):
    """The job's Python stopped (SIGSTOP) inside the block, continued after it."""
    pid = job_python(job)
    os.kill(pid, signal.SIGSTOP)
    while _status(pid)[0] not in "TX":
        time.sleep(0.01)
    try:
        yield pid
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGCONT)


def signalled(pid: int, sig: signal.Signals, timeout=120) -> None:
    """Wait until the scheduler's ``sig`` reaches the stopped process: slurmstepd sends a stopped
    task SIGCONT with it; where it only waits (pending in /proc), continue the process here."""
    deadline = time.time() + timeout
    while True:
        state, status = _status(pid)
        if state != "T":
            return  # continued by the scheduler (or ended)
        masks = (int(m, 16) for m in re.findall(r"(?:SigPnd|ShdPnd):\s*(\w+)", status))
        if any(m >> (sig - 1) & 1 for m in masks):
            os.kill(pid, signal.SIGCONT)
            return
        assert time.time() < deadline, f"no {sig.name} reached {pid} within {timeout}s"
        time.sleep(0.1)


def stop_once_checkpointed(held: contextlib.ExitStack, *jobs, timeout=180) -> list[tuple[str, int]]:
    """Each ``(sweep, index, run_dir)`` job stopped (:func:`stopped`, until ``held`` closes) as
    soon as it has checkpointed, all watched at once: ``[(job id, its Python's PID)]``."""
    found, deadline = {}, time.time() + timeout
    while len(found) < len(jobs):
        for n, job in enumerate(jobs):
            if n not in found and (name := checkpointed(*job)):
                found[n] = name, held.enter_context(stopped(name))
        assert time.time() < deadline, (
            f"no checkpoint within {timeout}s: {[j for n, j in enumerate(jobs) if n not in found]}"
        )
        time.sleep(0.05)
    return [found[n] for n in range(len(jobs))]


def interrupt(env, job: str, pid: int, sig: signal.Signals, *command) -> None:
    """The SLURM ``command`` on the stopped ``job``, and the wait until its ``sig`` reaches it."""
    slurm(env, *command, job)
    signalled(pid, sig)


def run_minutes(env, job) -> int:
    """Whole minutes the job has run (``squeue`` ``%M``: ``[[days-]hours:]minutes:seconds``)."""
    clock = slurm(env, "squeue", "-h", "-j", job, "-o", "%M").strip().replace("-", ":")
    *rest, minutes, _ = [int(x) for x in clock.split(":")]
    return minutes + 60 * (rest[-1] if rest else 0) + 1440 * (rest[0] if len(rest) == 2 else 0)


def accounted(env, jobs, timeout=120) -> str:
    """``sacct`` rows (JobIDRaw|ReqMem|ReqCPUS|State) of the jobs once the accounting has them all
    ended (slurmdbd records a job's end shortly after it leaves the queue)."""
    deadline = time.time() + timeout
    while True:
        acct = slurm(
            env, "sacct", "-X", "-n", "-P", "-o", "JobIDRaw,ReqMem,ReqCPUS,State", "-j", ",".join(jobs)
        )
        if not any(s in acct for s in ("RUNNING", "PENDING", "COMPLETING", "REQUEUED")):
            return acct
        assert time.time() < deadline, acct
        time.sleep(0.5)


def drained(env, timeout=300):
    """Wait until the cluster runs no job (a failed job's mates go on after the launcher exits)."""
    deadline = time.time() + timeout
    while slurm(env, "squeue", "-h").strip():
        assert time.time() < deadline, slurm(env, "squeue")
        time.sleep(0.5)


def same_run(a: dict, b: dict):
    assert a["status"] == b["status"] == "done"
    assert a["eval_curve"] == b["eval_curve"]
    assert a["final_performance"] == b["final_performance"]


def run_dir(sweep, seed, tag="standard"):
    return sweep / f"fetch_reach/mlp/{tag}/seed{seed}"


@pytest.fixture(scope="module")
def refs(tmp_path_factory):
    """Uninterrupted runs of the configs the tests interrupt: seeds 0, 1, 2."""
    root = tmp_path_factory.mktemp("reference")
    pair = reference(root, *SHORT, "seed=0", "ensemble.size=2")  # as a pack (a member is its lone run)
    procs = {0: pair, 1: pair, 2: reference(root / "standard/seed2", *SHORT, "seed=2")}

    def result_of(seed):
        assert procs[seed].wait(timeout=400) == 0, finish(procs[seed])
        return result(root / f"standard/seed{seed}")

    yield result_of
    for proc in set(procs.values()):
        proc.kill()


def report(sweep, out) -> str:
    rep = run_app("lrprl-report", f"sweeps=[{sweep}]", f"out={out}")
    assert rep.returncode == 0, rep.stderr[-2000:]
    return (out / "report.md").read_text()


def test_a_sweep_with_an_ensemble_job_and_a_cancelled_one_reports_it_and_a_relaunch_completes_it(
    cluster, refs, tmp_path
):
    sweep = tmp_path / "sweep"
    # 2 settings x 2 seeds: standard as two lone jobs, occlude:goal as one job of both seeds
    lone = launch(cluster, sweep, *SHORT, "seed=0,1", "setting=standard")
    pair = launch(cluster, sweep, *SHORT, "seed=0", "ensemble.size=2", "setting=occlude:goal")
    with contextlib.ExitStack() as held:  # standard seed 0, mid-run
        ((job, pid),) = stop_once_checkpointed(held, (sweep, 0, run_dir(sweep, 0)))
        interrupt(cluster, job, pid, signal.SIGTERM, "scancel")
    out = finish(lone) + finish(pair)
    assert "Submitit 'slurm'" in out and pair.returncode == 0, out[-3000:]
    assert lone.returncode != 0  # the launcher reports the cancelled job; its mate went on
    drained(cluster)
    cancelled = result(run_dir(sweep, 0))
    assert cancelled["status"] == "terminated", out[-3000:]
    assert "SIGTERM received" in cancelled["error"] and "checkpointed" in cancelled["error"]
    md = report(sweep, tmp_path / "report")
    assert "standard seed 0: **terminated** — SIGTERM received" in md

    kept = {p: p.stat().st_mtime_ns for p in sweep.rglob("run.mcap") if p.parent != run_dir(sweep, 0)}
    again = launch(cluster, sweep, *SHORT, "seed=0,1", "setting=standard")
    out += finish(again)
    assert again.returncode == 0, out[-3000:]
    assert {p: p.stat().st_mtime_ns for p in kept} == kept  # only the cancelled run trained
    same_run(result(run_dir(sweep, 0)), refs(0))

    runs = {p.parent: json.loads(p.read_text()) for p in sweep.rglob("result.json")}
    assert len(runs) == 4 and all(r["status"] == "done" for r in runs.values()), out[-3000:]
    jobs = {r["host"]["slurm_job"] for r in runs.values()}
    ensemble = {r["host"]["slurm_job"] for d, r in runs.items() if "occlude" in str(d)}
    assert len(jobs) == 3 and len(ensemble) == 1  # 2 lone jobs (seed 0's relaunched) + 1 job of two runs
    assert all(r["host"]["torch_threads"] == 1 for r in runs.values())  # cpus_per_task
    # memory per job follows its runs' replay buffers (lrprl.runs.resources.job_mem_gb)
    from lrprl.runs.resources import job_mem_gb

    config = next(iter(runs.values()))["config"]
    lone_gb, pair_gb = job_mem_gb(config), job_mem_gb(config | {"ensemble": {"size": 2, "settings": []}})
    acct = accounted(cluster, jobs)
    rows = (line.split("|") for line in acct.splitlines())  # (-j of an array's first task: all its tasks)
    by_job = {r[0]: r for r in rows if r[0] in jobs}
    assert {r[2] for r in by_job.values()} == {"1"} and {r[3] for r in by_job.values()} == {"COMPLETED"}, acct
    assert by_job[ensemble.pop()][1] == f"{pair_gb}G"
    assert sorted({r[1] for r in by_job.values()}) == sorted({f"{lone_gb}G", f"{pair_gb}G"})
    md = report(sweep, tmp_path / "report")
    assert (
        "| standard | 2 |" in md and "| occlude:goal | 2 |" in md and "Runs not in the statistics" not in md
    )


def test_preempted_requeued_and_timed_out_jobs_resume_bit_for_bit(cluster, refs, tmp_path):
    sweep, timed = tmp_path / "sweep", tmp_path / "timed"
    short = launch(cluster, sweep, *SHORT, "seed=0,1", "hydra.launcher.timeout_min=10")
    long = launch(
        cluster, timed, *SHORT, "seed=2", "hydra.launcher.timeout_min=10", "hydra.launcher.signal_delay_s=150"
    )
    # seed 0: warned (USR2, as a preemption); seed 1: requeued by the scheduler; seed 2: its time
    # limit cut to 1-2 minutes ahead (the warning is due at the next check), given back once it is
    # requeued; each stopped from its first checkpoint until the signal reaches it
    with contextlib.ExitStack() as held:
        warn, requeue, (timed_job, python) = stop_once_checkpointed(
            held, (sweep, 0, run_dir(sweep, 0)), (sweep, 1, run_dir(sweep, 1)), (timed, 0, run_dir(timed, 2))
        )
        interrupt(cluster, *warn, signal.SIGUSR2, "scancel", "--signal=USR2")
        interrupt(cluster, *requeue, signal.SIGTERM, "scontrol", "requeue")
        limit = run_minutes(cluster, timed_job) + 2
        slurm(cluster, "scontrol", "update", f"JobId={timed_job}", f"TimeLimit={limit}")
        signalled(python, signal.SIGUSR2)  # at slurmctld's next limit check
    requeued(timed)
    slurm(cluster, "scontrol", "update", f"JobId={timed_job}", "TimeLimit=10")
    logs = finish(short) + finish(long)
    assert short.returncode == long.returncode == 0, logs[-3000:]
    drained(cluster)
    interrupted = {0: run_dir(sweep, 0), 1: run_dir(sweep, 1), 2: run_dir(timed, 2)}
    for s, d in interrupted.items():
        same_run(result(d), refs(s))
    # what each job's log shows: the warning caught, the job requeued by submitit
    for folder in (sweep, timed):
        out = "".join(p.read_text() for p in folder.glob(".submitit/*/*_log.out"))
        assert "Caught signal SIGUSR2" in out and "Requeued job" in out, out[-3000:]
    from lrprl.runs.mcap_log import read_log

    for d in interrupted.values():
        assert read_log(d / "run.mcap").topic("/resume"), d  # each resumed from a checkpoint
    ids = ",".join(result(d)["host"]["slurm_job"] for d in interrupted.values())
    restarts = slurm(cluster, "sacct", "-X", "-n", "-P", "-D", "-o", "JobID,State", "-j", ids)
    assert "REQUEUED" in restarts or "PREEMPTED" in restarts, restarts

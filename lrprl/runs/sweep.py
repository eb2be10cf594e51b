"""Launch support: check a launch before Hydra writes anything (a Hydra callback, registered in
``conf/train.yaml``).

A multirun: Hydra composes a job's config only when the launcher reaches it, so a misspelt
entity in the last of 420 jobs would surface hours in. :class:`ValidateLaunch` expands the sweep
the way the basic sweeper does, composes each distinct job config (seeds dropped: they cannot
make a name invalid) and checks it (:func:`lrprl.runs.checks.check_job`), and checks that a SLURM
launcher has a cluster to submit to; any error stops the multirun (exit status 1) with every
message before a job is launched or a file written.

A single run: before Hydra creates the run directory and writes its ``.hydra/`` there, the
directory must be creatable and every run of the job must be free of another config's result or
checkpoints (:func:`lrprl.runs.run.check`), so a refused relaunch leaves the run it refused untouched.
"""

from __future__ import annotations

import copy
import logging
import os
import shutil
import subprocess

from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.experimental.callback import Callback

log = logging.getLogger(__name__)
SEED_KEYS = ("seed",)


def job_overrides(config) -> list[list[str]]:
    """The override list of every job of the multirun ``config`` (sweeper params + command line)."""
    # pinned: hydra-core 1.3.8 — the basic sweeper's own split of the overrides into jobs (a
    # static method of an internal module; the sweep plugins do the same; tests/test_pins.py)
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper

    params = config.hydra.sweeper.get("params") or {}
    overrides = [f"{k}={v}" for k, v in params.items()] + list(config.hydra.overrides.task)
    parsed = OverridesParser.create().parse_overrides(overrides)
    return [job for batch in BasicSweeper.split_arguments(parsed, None) for job in batch]


def check_slurm(launcher) -> None:
    """A ``ValueError`` unless this machine can submit to a SLURM cluster (``sbatch`` on the
    PATH and ``sinfo`` answering), for a submitit SLURM launcher; nothing for the others."""
    if "SlurmLauncher" not in str(launcher.get("_target_", "")):
        return
    if not shutil.which("sbatch"):
        raise ValueError("hydra/launcher=slurm: no sbatch on this machine's PATH (no SLURM client installed)")
    conf = os.environ.get("SLURM_CONF", "/etc/slurm/slurm.conf")
    if not os.path.isfile(conf):  # (sinfo would look for a configless server for ~20 s first)
        raise ValueError(f"hydra/launcher=slurm: no SLURM configuration here ({conf} does not exist)")
    try:
        probe = subprocess.run(["sinfo", "-h", "-o", "%P"], capture_output=True, text=True, timeout=20)
        reason = probe.stderr.strip().splitlines()[-1] if probe.returncode else ""
    except (OSError, subprocess.TimeoutExpired) as e:
        reason = str(e)
    if reason:
        raise ValueError(f"hydra/launcher=slurm: no SLURM cluster answers here (sinfo: {reason})")


def job_config(config) -> dict:
    """The job's own config (Hydra's node dropped) as plain data."""
    from omegaconf import open_dict

    from lrprl.runs.run import plain_config

    job = copy.deepcopy(config)
    with open_dict(job):
        del job["hydra"]
    return plain_config(job)


class ValidateLaunch(Callback):
    def on_run_start(self, config, **kwargs) -> None:
        from lrprl.runs.checks import check_device, check_job, check_sources
        from lrprl.runs.run import (
            RunDirConflict,
            RunLocked,
            check,
            check_output_dir,
            check_unlocked,
            config_hash,
            member_dirs,
        )

        try:
            job_dir = check_output_dir(config.hydra.run.dir, "hydra.run.dir")
            job = job_config(config)
            runs = check_job(job)
            check_sources(runs)
            for run, run_dir in zip(runs, member_dirs(job_dir, job, runs).values()):
                check(run_dir, config_hash(run))
                check_unlocked(run_dir)  # (before Hydra rewrites the .hydra/ record of a run in training)
            check_device(job["device"])  # (a CUDA index loads torch: last, after every check that does not)
        except (ValueError, RunDirConflict, RunLocked) as e:
            raise SystemExit(f"lrprl-train: {e}") from None

    def on_multirun_start(self, config, **kwargs) -> None:
        from hydra import compose

        from lrprl.runs.checks import check_job, check_sources
        from lrprl.runs.run import check_output_dir, plain_config

        try:
            check_slurm(config.hydra.launcher)
            check_output_dir(config.hydra.sweep.dir, "hydra.sweep.dir")
        except ValueError as e:
            raise SystemExit(f"lrprl: {e}; no job was started") from None
        try:
            jobs = job_overrides(config)
        except Exception as e:  # a sweeper value that cannot be resolved, e.g. a bad ensemble.size
            cause = str(e.__cause__ or e).splitlines()[0]
            raise SystemExit(f"lrprl: the sweep cannot be expanded, no job was started: {cause}") from None
        distinct = {tuple(o for o in job if o.split("=", 1)[0].lstrip("+~") not in SEED_KEYS) for job in jobs}
        errors = []
        for job in sorted(distinct):
            try:
                job_config = plain_config(compose(config_name="train", overrides=list(job)))
                check_sources(check_job(job_config | {"ensemble": job_config["ensemble"] | {"size": 1}}))
            except Exception as e:  # reported together below
                errors.append(f"  {' '.join(job) or '(no overrides)'}: {e}")
        if errors:
            # Hydra turns a callback's exceptions into warnings; SystemExit stops the multirun
            raise SystemExit(
                f"lrprl: {len(errors)} of {len(distinct)} distinct job configs are invalid, no job was started:\n"
                + "\n".join(errors)
            )
        log.info(f"validated {len(jobs)} jobs ({len(distinct)} distinct configs)")

"""Sweep support: validate every job of a Hydra multirun before any job starts.

Hydra composes a job's config only when the launcher reaches it, so a misspelt entity in the
last of 420 jobs would surface hours in. :class:`ValidateSweep` (a Hydra callback, registered in
``conf/train.yaml``) expands the sweep the way the basic sweeper does, composes each distinct job
config (seeds dropped: they cannot make a name invalid) and checks its env, entity and joint
names; any error stops the multirun (exit status 1) with every message before a job is launched.
"""

from __future__ import annotations

import logging

from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.experimental.callback import Callback

log = logging.getLogger(__name__)
SEED_KEYS = ("seed",)


def job_overrides(config) -> list[list[str]]:
    """The override list of every job of the multirun ``config`` (sweeper params + command line)."""
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper

    params = config.hydra.sweeper.get("params") or {}
    overrides = [f"{k}={v}" for k, v in params.items()] + list(config.hydra.overrides.task)
    parsed = OverridesParser.create().parse_overrides(overrides)
    return [job for batch in BasicSweeper.split_arguments(parsed, None) for job in batch]


class ValidateSweep(Callback):
    def on_multirun_start(self, config, **kwargs) -> None:
        from hydra import compose

        from lrprl.config import check_job
        from lrprl.run import plain_config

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
                check_job(job_config | {"ensemble": job_config["ensemble"] | {"size": 1}})
            except Exception as e:  # reported together below
                errors.append(f"  {' '.join(job) or '(no overrides)'}: {e}")
        if errors:
            # Hydra turns a callback's exceptions into warnings; SystemExit stops the multirun
            raise SystemExit(
                f"lrprl: {len(errors)} of {len(distinct)} distinct job configs are invalid, no job was started:\n"
                + "\n".join(errors)
            )
        log.info(f"validated {len(jobs)} jobs ({len(distinct)} distinct configs)")

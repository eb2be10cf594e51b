"""Command-line apps: lrprl-train, lrprl-explain, lrprl-faithfulness, lrprl-report, lrprl-video (Hydra) and lrprl-inspect."""

from __future__ import annotations

import os
from contextlib import contextmanager


def register() -> None:
    """Register the apps' schemas (``train_schema``, ``explain_schema``, ``faithfulness_schema``,
    ``report_schema``, ``video_schema``) and the ``${lrprl.*}`` resolvers ``conf/`` uses (:mod:`lrprl.runs.resolvers`)."""
    from hydra.core.config_store import ConfigStore

    from lrprl.apps.schemas import ExplainConfig, FaithfulnessConfig, ReportConfig, VideoConfig
    from lrprl.runs.config import TrainConfig
    from lrprl.runs.resolvers import register_resolvers

    if not os.environ.get("LRPRL_VERBOSE"):  # PyOpenGL's "No OpenGL_accelerate module loaded"
        import logging

        logging.getLogger("OpenGL").setLevel(logging.WARNING)
    store = ConfigStore.instance()
    for name, node in (
        ("train", TrainConfig),
        ("explain", ExplainConfig),
        ("faithfulness", FaithfulnessConfig),
        ("report", ReportConfig),
        ("video", VideoConfig),
    ):
        store.store(name=f"{name}_schema", node=node)
    register_resolvers()


@contextmanager
def one_line_errors(app: str, errors: tuple[type[BaseException], ...], reraise: bool = False):
    """Turn the user's errors (bad input, a locked or conflicting run) into one line on stderr and
    exit status 1; ``HYDRA_FULL_ERROR=1`` (Hydra's convention) or ``reraise`` (a multirun job,
    whose failure Hydra must record without stopping the sweep) keeps the exception."""
    try:
        yield
    except errors as e:
        if reraise or os.environ.get("HYDRA_FULL_ERROR") == "1":
            raise
        raise SystemExit(f"{app}: {e}") from None

"""Command-line apps: lrprl-train, lrprl-explain, lrprl-report (Hydra) and lrprl-inspect."""

from __future__ import annotations

import os
from contextlib import contextmanager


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

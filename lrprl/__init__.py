"""lrprl: explain robot policies with graph-network SAC and Layer-wise Relevance Propagation."""

__version__ = "0.3.0"

import os as _os

if not _os.environ.get("LRPRL_VERBOSE"):  # libraries' INFO lines only with LRPRL_VERBOSE=1:
    _os.environ.setdefault(
        "RL_LOGGING_LEVEL", "WARNING"
    )  # TorchRL's, one per replay buffer (read at its import)

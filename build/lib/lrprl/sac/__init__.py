"""Phase one of the paper: Soft Actor-Critic (Haarnoja et al. 2018b: twin Q, automatic
temperature) training GN or MLP policies — K runs at once along a member axis, a lone run being
K = 1. One concept a module:

* :mod:`~lrprl.sac.loss` — the member-axis SAC loss, a TorchRL ``LossModule``;
* :mod:`~lrprl.sac.member_axis` — networks applied with stacked parameters;
* :mod:`~lrprl.sac.member_state` — one member's slice of the stacked state (checkpoints, export);
* :mod:`~lrprl.sac.collection` — the members' envs stepped as one batched env, one collector;
* :mod:`~lrprl.sac.member` and :mod:`~lrprl.sac.record` — one run's lifecycle and files;
* :mod:`~lrprl.sac.loop` — the algorithm: collect → store → update → evaluate → checkpoint.
"""

from lrprl.sac.loop import DivergedError, train, train_job
from lrprl.sac.member import EVAL_SEED_OFFSET

__all__ = ["DivergedError", "EVAL_SEED_OFFSET", "train", "train_job"]

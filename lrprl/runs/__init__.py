"""The run layer: what every app shares about a run, apart from what it trains or explains.

* :mod:`~lrprl.runs.config` — the structured config (schema of ``conf/``) and its checks;
* :mod:`~lrprl.runs.run` — the run directory: layout, ``result.json``, config hash, finding runs;
* :mod:`~lrprl.runs.checkpoint` — atomic checkpoints; :mod:`~lrprl.runs.preemption` — signals;
* :mod:`~lrprl.runs.mcap_log` (read, write; no torch) and :mod:`~lrprl.runs.mcap_logger`
  (TorchRL's ``Logger`` over it) — the MCAP run log;
* :mod:`~lrprl.runs.sweep`, :mod:`~lrprl.runs.resolvers`, :mod:`~lrprl.runs.resources` — launches:
  checks before Hydra writes, the ``${lrprl.*}`` resolvers, the memory a job asks for.

Nothing here imports torch at import time but the checkpoint and logger modules.
"""

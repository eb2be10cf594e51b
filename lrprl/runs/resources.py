"""What a training job asks a scheduler for: memory for its replay buffers.

A job trains ``ensemble.size`` × max(1, |``ensemble.settings``|) runs; each run's replay buffer
(a ``LazyTensorStorage``) takes its whole capacity at the first write, ``buffer_size`` rows of
the transition SAC stores (:func:`lrprl.sac.loss.batch_keys`). So a job needs::

    mem = base + runs × (per_run + buffer_size × row_bytes)

``row_bytes`` follows from the robot's entity graph alone (no env built, no torch): float32
observation keys, now and next — the flat ``observation`` (``obs_dim``) and, for a GN, the
graph's ``edges`` (E × edge_dim) and ``globals`` — the float32 action, the next step's float32
``reward`` and bool ``terminated``, and the int64 row ``index`` the buffer adds. A GN actor with
an MLP critic stores both observations. ``tests/test_resources.py`` checks it against the bytes
the trainer's own buffer takes. ``base`` covers the interpreter, torch and MuJoCo; ``per_run`` a
run's envs and networks.
"""

from __future__ import annotations

import math

GIB = 2**30
FLOAT32, BOOL, INT64 = 4, 1, 8


def row_bytes(config: dict) -> int:
    """Bytes of one stored transition of a run config (plain dict)."""
    from lrprl.envs.options import EnvOptions

    env = config["env"]  # the robot's whole graph: an occluded entity's dims counted (a bound)
    graph = EnvOptions(env["name"], include_rootx=bool(env.get("include_rootx")),
                       gravity_compensation=bool(env.get("gravity_compensation"))).graph  # fmt: skip
    net = config["net"]
    kinds = {net["kind"], net.get("critic") or net["kind"]}
    obs = graph.obs_dim if "mlp" in kinds else 0
    if "gn" in kinds:
        obs += len(graph.senders) * graph.edge_dim + len(graph.global_index)
    return 2 * obs * FLOAT32 + len(graph.action_names) * FLOAT32 + FLOAT32 + BOOL + INT64


def job_mem_gb(config: dict, base_gb: float = 2.0, per_run_gb: float = 0.25) -> int:
    """Whole GiB a job of ``config`` (plain dict) needs: the module docstring's ``mem``."""
    ensemble = config.get("ensemble") or {}
    runs = int(ensemble.get("size", 1)) * max(1, len(ensemble.get("settings") or []))
    buffers = runs * int(config["sac"]["buffer_size"]) * row_bytes(config) / GIB
    return math.ceil(base_gb + runs * per_run_gb + buffers)

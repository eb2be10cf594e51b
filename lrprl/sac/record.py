"""What a run records of itself: its counters, ``result.json`` and the MCAP log it appends to
(the files are :mod:`lrprl.runs.run`'s contract)."""

from __future__ import annotations

import json
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path

import torch
from omegaconf import OmegaConf

from lrprl.envs import EnvOptions
from lrprl.runs import run
from lrprl.runs.mcap_log import McapWriter, rewrite_log


@dataclass
class Progress:
    """The counters a checkpoint carries."""

    frames: int = 0
    episodes: int = 0
    updates: int = 0
    evals: list[dict] = field(default_factory=list)
    # the training's cost so far, summed over a resumed run's parts; a pack's shared equally
    # among its members (lrprl.sac.loop.Trainer.charge)
    wall_s: float = 0.0
    cpu_s: float = 0.0

    def summary(self, final_k: int) -> dict:
        """``result.json``'s numbers: final performance = mean eval return of the last ``final_k``
        (``None`` for a run without evaluations, ``budget.eval_every=0``)."""
        last = self.evals[-final_k:]
        out = {
            "frames": self.frames,
            "episodes": self.episodes,
            "updates": self.updates,
            "final_performance": sum(e["return"] for e in last) / len(last) if last else None,
            "eval_curve": self.evals,
            "train_wall_s": round(self.wall_s, 1),
            "train_cpu_s": round(self.cpu_s, 1),
        }
        if last and "success" in last[0]:
            out["final_success"] = sum(e["success"] for e in last) / len(last)
        return out


def new_result(config: dict, chash: str, source) -> dict:
    """A run's ``result.json`` while it trains; ``source``: the ``(run_dir, result)`` it adapts."""
    graph = EnvOptions.of_config(config).graph
    result = {"status": "running", "config_hash": chash, "config": config}
    result["host"] = {"torch_threads": torch.get_num_threads(), "slurm_job": os.environ.get("SLURM_JOB_ID")}
    result.update(entities=list(graph.entities), actions=list(graph.action_names))
    if source is not None:
        result["init_from"] = provenance(*source)
    return result


def provenance(source: Path, result: dict) -> dict:
    """What an adapting run records of the run it starts from."""
    last = (result.get("eval_curve") or [{}])[-1]
    out = {
        "run_dir": str(source),
        "config_hash": result["config_hash"],
        "frames": result.get("frames"),
        "final_performance": result.get("final_performance"),
        "final_success": result.get("final_success"),
    }
    if "entity_importance" in last:  # the healthy policy's importance at its last evaluation
        out.update(entity_importance=last["entity_importance"], joint_importance=last["joint_importance"])
    return out


def write_result(run_dir: Path, result: dict) -> None:
    """``result.json``; on a full disk, a line on stderr saying how the run ended instead."""
    try:
        run.write_result(run_dir, result)
    except OSError as e:
        (run_dir / (run.RESULT + ".tmp")).unlink(missing_ok=True)
        print(
            f"lrprl: could not write {run_dir / run.RESULT} ({e}); status was {result['status']}",
            file=sys.stderr,
        )


def open_log(run_dir: Path, config: dict, chash: str, frames: int, skipped, init_from=None) -> McapWriter:
    """A fresh log, or — resuming (``skipped`` is a list, maybe empty) — the old log's messages
    up to the checkpoint's frame, a ``/resume`` message, then new ones."""
    metadata = {"config": {"json": json.dumps(config), "yaml": OmegaConf.to_yaml(config), "hash": chash}}
    if init_from:
        metadata["init_from"] = {"json": json.dumps(init_from), "run_dir": init_from["run_dir"]}
    path = run_dir / run.LOG
    if skipped is None or not (path.exists() or path.with_name("prev-" + run.LOG).exists()):
        return McapWriter(path, metadata)
    writer, old = rewrite_log(path, keep=lambda _, m: m.get("frame", 0) <= frames, metadata=metadata)
    kept = sum(1 for m in old.messages if m[2].get("frame", 0) <= frames)
    writer.log(
        "/resume",
        {"frame": frames, "previous_log": old.error or "complete", "dropped": len(old.messages) - kept},
    )
    if skipped:
        writer.log("/resume", {"frame": frames, "skipped_checkpoints": skipped})
    writer.flush()
    return writer

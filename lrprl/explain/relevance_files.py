"""The files of an explanation (:func:`lrprl.explain.relevance.explain`): ``relevance.json``,
``relevance.npz``, the heatmap (and each seed's), the importances, and importance over training
from the ``/relevance`` messages the runs logged while they trained."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch

from lrprl.analysis.figures import (
    heatmap_figure,
    importance_figure,
    importance_over_training_figure,
    seed_heatmaps_figure,
)
from lrprl.lrp.algorithm import RELEVANCE_TOPIC, heatmap
from lrprl.runs.finding import find_runs
from lrprl.runs.mcap_log import read_log
from lrprl.runs.run import LOG


def write(out: Path, report: dict, per_run: torch.Tensor) -> None:
    """relevance.json, relevance.npz, heatmap.png, importance.png (error bars: std over seeds) and,
    for several seeds, heatmap_seeds.png (each seed's own heatmap)."""
    (out / "relevance.json").write_text(json.dumps(report, indent=2))
    actions, entities = report["actions"], report["entities"]
    arrays = {
        k: np.asarray(report[k]) for k in ("relevance", "heatmap", "entity_importance", "joint_importance")
    }
    np.savez(
        out / "relevance.npz",
        per_run=per_run.numpy(),
        actions=np.asarray(actions),
        entities=np.asarray(entities),
        **arrays,
    )
    n, title = len(per_run), figure_title(report)
    heatmap_figure(arrays["heatmap"], actions, entities, out / "heatmap.png", title)
    if n > 1:
        seeds = [r["seed"] for r in report["per_run"]]
        own = np.stack([heatmap(m).numpy() for m in per_run])
        seed_heatmaps_figure(own, seeds, actions, entities, out / "heatmap_seeds.png", title)
    spread = {
        k: np.std([r[k] for r in report["per_run"]], axis=0, ddof=1) if n > 1 else None
        for k in ("entity_importance", "joint_importance")
    }
    importance_figure(
        entities,
        report["entity_importance"],
        actions,
        report["joint_importance"],
        out / "importance.png",
        spread["entity_importance"],
        spread["joint_importance"],
    )


def figure_title(report: dict) -> str:
    """The heatmap's title: robot, net, seeds and episodes of a ``relevance.json``."""
    n = len(report["per_run"])
    return f"{report['env']} {report['net'].upper()}: LRP relevance, {n} seed{'s' * (n > 1)} x {report['episodes']} episodes"


def importance_over_training(runs, out: Path) -> Path | None:
    """Plot entity importance against frames from the ``/relevance`` messages logged during training."""
    curves = {}
    entities = None
    for run_dir in find_runs(runs):
        if not (Path(run_dir) / LOG).is_file():
            continue
        log = read_log(Path(run_dir) / LOG)
        msgs = [m for m in log.topic(RELEVANCE_TOPIC) if m.get("source") == "training"]
        for m in msgs:
            curves.setdefault(m["frame"], []).append(m["entity_importance"])
            entities = m["entities"]
    if not curves:
        return None
    frames = sorted(curves)
    mean = np.array([np.mean(curves[f], axis=0) for f in frames])
    path = Path(out) / "importance_over_training.png"
    importance_over_training_figure(frames, mean, entities, path)
    return path


def write_repooled(relevance_json, seed_norm: str) -> Path:
    """Beside a ``relevance.json``: ``relevance_seed_norm_<norm>.json`` and
    ``heatmap_seed_norm_<norm>.png``, its seeds pooled with ``seed_norm``
    (:func:`lrprl.explain.relevance.repool`). Returns the JSON's path."""
    from lrprl.explain.relevance import repool

    path = Path(relevance_json)
    report = repool(json.loads(path.read_text()), seed_norm)
    out = path.with_name(f"relevance_seed_norm_{seed_norm}.json")
    out.write_text(json.dumps(report, indent=2))
    title = figure_title(report) + f", seeds pooled with seed_norm={seed_norm}"
    heatmap_figure(np.asarray(report["heatmap"]), report["actions"], report["entities"],
                   path.with_name(f"heatmap_seed_norm_{seed_norm}.png"), title)  # fmt: skip
    return out

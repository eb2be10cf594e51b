"""Phase one, second half: explain trained policies with LRP (Algorithm 1) and aggregate seeds.

For every run directory: load the final policy from its checkpoint, run ``episodes``
deterministic episodes in the run's own environment (ablations included), explain every visited
state, average (Algorithm 1). Across runs (seeds) the matrices are averaged; the heatmap and the
importances of that mean are reported, with the per-seed values beside them.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import torch

from lrprl import checkpoint
from lrprl.analysis.figures import heatmap_figure, importance_figure, importance_over_training_figure
from lrprl.envs import make_env
from lrprl.logging import read_log, write_log
from lrprl.lrp import LRP, make_rule
from lrprl.lrp.algorithm import (
    RELEVANCE_TOPIC,
    average,
    entity_importance,
    joint_importance,
    relevance_message,
    rollout_states,
    scores,
)
from lrprl.sac import CHECKPOINTS, LOG, RESULT, build, env_kwargs, read_result

EXPLAIN_SEED_OFFSET = 2_000_029


def find_runs(paths) -> list[Path]:
    """Run directories (holding ``result.json``) at or below each path, sorted."""
    found = set()
    for p in map(Path, paths):
        if (p / RESULT).is_file():
            found.add(p)
        elif p.is_dir():
            found.update(r.parent for r in p.rglob(RESULT))
        else:
            raise FileNotFoundError(f"{p}: no such run or sweep directory")
    return sorted(found)


def load_policy(run_dir: Path, device="cpu"):
    """``(actor, config)`` of a trained run, from its newest readable checkpoint."""
    result = read_result(run_dir)
    if result is None:
        raise ValueError(f"{run_dir}: no readable {RESULT}")
    config = result["config"]
    ckpt = checkpoint.latest(Path(run_dir) / CHECKPOINTS)
    if ckpt is None:
        raise ValueError(f"{run_dir}: no checkpoint")
    _, _, actor, loss, *_ = build(config, torch.device(device))
    loss.load_state_dict(checkpoint.load_state(ckpt)["loss"])
    return actor, config, int(ckpt.name)


def explain_run(run_dir: Path, episodes: int, rule, sign: str = "signed", seed_at: str = "mean"):
    """Algorithm 1 on one run: ``(R [h, C], info)``."""
    actor, config, frames = load_policy(run_dir)
    env = make_env(**env_kwargs(config), seed=config["seed"] + EXPLAIN_SEED_OFFSET)
    states = rollout_states(env, actor, episodes)
    lrp = LRP(actor, env.entity_graph, rule, track_absorbed=False, seed_at=seed_at)
    r = average(lrp(states).entities, sign)
    graph = env.entity_graph
    info = {
        "run_dir": str(run_dir),
        "seed": config["seed"],
        "frames": frames,
        "steps": int(states.shape[0]),
        "env": config["env"]["name"],
        "net": config["net"]["kind"],
        "actions": list(graph.action_names),
        "entities": list(graph.entities),
    }
    return r, info


def log_relevance(run_dir: Path, message: dict) -> None:
    """Add a ``/relevance`` message to a finished run log (rewritten atomically)."""
    path = Path(run_dir) / LOG
    old = read_log(path)
    tmp = path.with_suffix(".tmp.mcap")
    writer = write_log(tmp, old)
    writer.log(RELEVANCE_TOPIC, message)
    writer.close()
    os.replace(tmp, path)


def explain(
    runs,
    out: Path,
    episodes: int = 20,
    rule=None,
    sign: str = "signed",
    log_to_runs: bool = True,
    seed_at: str = "mean",
) -> dict:
    """Explain every run found under ``runs``; write relevance.json/.npz and the figures in ``out``."""
    rule = rule or make_rule("epsilon")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    matrices, infos, skipped = [], [], []
    for run_dir in find_runs(runs):
        result = read_result(run_dir) or {}
        if result.get("status") != "done":
            skipped.append(
                {"run_dir": str(run_dir), "reason": f"status {result.get('status', 'unreadable')}"}
            )
            continue
        try:
            r, info = explain_run(run_dir, episodes, rule, sign, seed_at)
        except (ValueError, checkpoint.CheckpointError) as e:
            skipped.append({"run_dir": str(run_dir), "reason": str(e)})
            continue
        if infos and (info["actions"], info["entities"]) != (infos[0]["actions"], infos[0]["entities"]):
            skipped.append(
                {"run_dir": str(run_dir), "reason": "different actions/entities from the first run"}
            )
            continue
        matrices.append(r)
        infos.append(info)
        if log_to_runs:
            log_relevance(
                run_dir,
                relevance_message(
                    r,
                    info["frames"],
                    info["actions"],
                    info["entities"],
                    episodes=episodes,
                    source="lrprl-explain",
                ),
            )
    if not matrices:
        raise ValueError(f"no explainable run under {list(map(str, runs))}: {skipped}")
    per_run = torch.stack(matrices)
    mean = per_run.mean(0)
    actions, entities = infos[0]["actions"], infos[0]["entities"]
    s = scores(mean)
    per_seed_entity = torch.stack([entity_importance(m) for m in matrices])
    per_seed_joint = torch.stack([joint_importance(m) for m in matrices])
    report = {
        "env": infos[0]["env"],
        "net": infos[0]["net"],
        "rule": {k: v for k, v in vars(rule).items()} | {"name": type(rule).__name__},
        "sign": sign,
        "seed_at": seed_at,
        "episodes": episodes,
        "actions": actions,
        "entities": entities,
        "relevance": mean.tolist(),
        **s,
        "per_run": [
            info | {"relevance": m.tolist(), "entity_importance": e.tolist(), "joint_importance": j.tolist()}
            for info, m, e, j in zip(infos, matrices, per_seed_entity, per_seed_joint)
        ],
        "skipped": skipped,
    }
    (out / "relevance.json").write_text(json.dumps(report, indent=2))
    np.savez(
        out / "relevance.npz",
        relevance=mean.numpy(),
        per_run=per_run.numpy(),
        heatmap=np.asarray(s["heatmap"]),
        entity_importance=np.asarray(s["entity_importance"]),
        joint_importance=np.asarray(s["joint_importance"]),
        actions=np.asarray(actions),
        entities=np.asarray(entities),
    )
    n = len(matrices)
    title = f"{report['env']} {report['net'].upper()}: LRP relevance, {n} seed{'s' * (n > 1)} x {episodes} episodes"
    heatmap_figure(np.asarray(s["heatmap"]), actions, entities, out / "heatmap.png", title)
    importance_figure(
        entities,
        s["entity_importance"],
        actions,
        s["joint_importance"],
        out / "importance.png",
        per_seed_entity.std(0).numpy() if n > 1 else None,
        per_seed_joint.std(0).numpy() if n > 1 else None,
    )
    return report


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

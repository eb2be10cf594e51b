"""Finding runs below the paths a user names, and judging what is found: the done runs an
analysis reads (the others reported, not fatal), whether a run's files belong together, whether
its policy can be loaded — before torch loads. Pure Python, as :mod:`lrprl.runs.run`."""

from __future__ import annotations

import re
import zipfile
from pathlib import Path

from lrprl.envs.setting import Setting, of_config
from lrprl.runs.run import (
    CHECKPOINTS,
    POLICY,
    RESULT,
    checkpoint_hash,
    config_hash,
    has_checkpoints,
    read_result,
)


def launched_config(run_dir) -> dict:
    """The config Hydra launched in ``run_dir`` (``.hydra/config.yaml``), interpolations resolved
    (Hydra stores it unresolved, e.g. ``setting: ${ensemble.settings.0}``) where they can be."""
    from omegaconf import OmegaConf

    config = OmegaConf.load(Path(run_dir) / ".hydra" / "config.yaml")
    try:
        return OmegaConf.to_container(config, resolve=True) or {}
    except Exception:  # an interpolation that needs lrprl's resolvers, not registered here
        return OmegaConf.to_container(config) or {}


def mismatch(run_dir, result: dict) -> str | None:
    """Why ``result`` does not belong in ``run_dir`` (None if it does), judged by the run's own
    files: its config hash must be its config's and its checkpoints', and a directory of the
    layout (``…/<setting tag>/seed<k>``) must be that config's seed and setting. (Not by
    ``.hydra/``: a launch refused for another config has rewritten it, the run is intact.)"""
    config = result.get("config") or {}
    chash = result.get("config_hash")
    if chash not in (None, config_hash(config)):
        return "result.json's config hash does not match its config"
    if checkpoint_hash(run_dir) not in (None, chash):
        return "result.json and the checkpoints beside it are of different configs"
    run_dir = Path(run_dir)
    seed = re.fullmatch(r"seed(\d+)", run_dir.name)
    if seed and int(seed.group(1)) != config.get("seed"):
        return f"result.json is seed {config.get('seed')}'s, in a directory of seed {seed.group(1)}"
    tag = of_config(config).tag if config else None
    if seed and tag and _is_tag(run_dir.parent.name) and run_dir.parent.name != tag:
        return f"result.json is the run of setting {tag}, in a directory of {run_dir.parent.name}"
    return None


def _is_tag(name: str) -> bool:
    try:
        Setting.from_tag(name)
    except (ValueError, KeyError, IndexError):
        return False
    return True


def done_runs(paths, skipped: list):
    """The done runs at or below ``paths`` (:func:`find_runs`), one at a time; each other run found
    is appended to ``skipped`` with its status (an analysis of the others goes on)."""
    for run_dir in find_runs(paths):
        status = (read_result(run_dir) or {}).get("status", "unreadable")
        if status != "done":
            skipped.append({"run_dir": str(run_dir), "reason": f"status {status}"})
            continue
        yield run_dir


def policy_problem(run_dir) -> str | None:
    """Why a run has no policy to load, told without torch; None where it may load. A run with
    checkpoints loads its newest readable one; one without needs ``actor.pt``, the zip archive
    that ``torch.save`` writes: an empty or cut file is not one."""
    run_dir = Path(run_dir)
    if "config" not in (read_result(run_dir) or {}):
        return f"{run_dir / RESULT} has no config (not written by lrprl-train)"
    if has_checkpoints(run_dir):  # the newest readable one loads: refused only if none can
        states = sorted((run_dir / CHECKPOINTS).glob("*/state.pt"))
        if states and not any(zipfile.is_zipfile(s) for s in states):
            return f"{run_dir / CHECKPOINTS}: every checkpoint's state.pt is unreadable (truncated, or not torch.save's)"
        return None
    path = run_dir / POLICY
    if not path.is_file():
        return f"{run_dir}: no checkpoint and no {POLICY}"
    size = path.stat().st_size
    if size == 0 or not zipfile.is_zipfile(path):
        what = "empty" if size == 0 else f"{size} bytes: truncated, or not a policy of this run"
        return f"{path} is unreadable ({what})"
    return None


def check_explainable(paths) -> None:
    """A ``ValueError`` unless some run at or below ``paths`` is done with a policy that may load
    (:func:`policy_problem`), naming why each run found is not; told without torch: what
    ``lrprl-explain`` and ``lrprl-faithfulness`` refuse in one line before their heavy imports."""
    skipped = []
    for run_dir in done_runs(paths, skipped):
        problem = policy_problem(run_dir)
        if not problem:
            return
        skipped.append({"run_dir": str(run_dir), "reason": problem})
    raise ValueError(f"no explainable run under {list(map(str, paths))}: {skipped}")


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


def started_runs(root: Path) -> list[Path]:
    """Run directories Hydra created below ``root`` that never wrote a ``result.json`` (killed,
    or failed before training): those whose ``.hydra/config.yaml`` is a training config."""
    out = []
    for cfg_path in sorted(Path(root).rglob(".hydra/config.yaml")):
        run_dir = cfg_path.parent.parent
        if not (run_dir / RESULT).is_file():
            out.append(run_dir)
    return out

"""Atomic checkpoints of a training run.

Layout under ``<run>/checkpoints/``: one folder per checkpoint, named by its frame count, holding
``state.pt`` (networks, optimiser, log-alpha, every RNG, counters, the config hash, the training
env's full state and the collector's carried step) and ``replay.pt`` (the filled part of the
replay buffer in storage order, with the writer's cursor), both loaded with ``weights_only=True``. A checkpoint is written into a temporary
folder and renamed into place, then ``latest.json`` is replaced atomically, then older folders
are removed, keeping the newest ``KEEP`` — a kill at any moment leaves the previous checkpoint
intact, and a corrupt newest checkpoint falls back to the one before it (:func:`restore`).
"""

from __future__ import annotations

import errno
import json
import os
import shutil
from pathlib import Path

import torch

LATEST = "latest.json"
KEEP = 2


class CheckpointError(RuntimeError):
    pass


def save(ckpt_dir: Path, frames: int, state: dict, replay_buffer, config_hash: str | None = None) -> Path:
    """Write a checkpoint atomically (module docstring); ``latest.json`` records ``config_hash``.

    A write that fails (a full disk: ``OSError`` from Python, ``RuntimeError`` from
    ``torch.save``'s writer) removes its temporary folder and raises
    :class:`CheckpointError` naming the previous checkpoint, which stays intact."""
    ckpt_dir.mkdir(parents=True, exist_ok=True)
    tmp = ckpt_dir / f".tmp-{frames}"
    shutil.rmtree(tmp, ignore_errors=True)
    try:
        tmp.mkdir()
        torch.save(state, tmp / "state.pt")
        _save_buffer(replay_buffer, tmp / "replay.pt")
    except (OSError, RuntimeError) as e:  # torch.save reports a full disk as a RuntimeError
        shutil.rmtree(tmp, ignore_errors=True)
        previous = latest(ckpt_dir)
        raise CheckpointError(
            f"could not write the checkpoint at frame {frames} ({_why(e, ckpt_dir)}); temporary files "
            f"removed, the last good checkpoint is {previous or 'none'}"
        ) from e
    final = ckpt_dir / f"{frames:012d}"
    shutil.rmtree(final, ignore_errors=True)
    os.replace(tmp, final)
    _write_json_atomic(ckpt_dir / LATEST, {"frames": frames, "path": final.name, "config_hash": config_hash})
    prune(ckpt_dir)
    return final


def _why(error: Exception, folder: Path) -> str:
    """A failed write in the user's words: a full disk said so, with the space left (torch's zip
    writer reports it as an internal ``RuntimeError``)."""
    free = shutil.disk_usage(folder).free
    if getattr(error, "errno", None) == errno.ENOSPC or (isinstance(error, RuntimeError) and free < 2**30):
        return f"the disk is full: {free / 2**20:.1f} MiB free in {folder}"
    return getattr(error, "strerror", None) or str(error).splitlines()[0]


def prune(ckpt_dir: Path) -> None:
    """Keep the newest ``KEEP`` complete checkpoints; remove older ones and temporary folders."""
    for old in _complete(ckpt_dir)[:-KEEP]:
        shutil.rmtree(old, ignore_errors=True)
    for tmp_left in ckpt_dir.glob(".tmp-*"):
        shutil.rmtree(tmp_left, ignore_errors=True)


def _complete(ckpt_dir: Path) -> list[Path]:
    """Checkpoint folders holding a state file, oldest first."""
    return sorted(
        p
        for p in ckpt_dir.iterdir()
        if p.is_dir() and not p.name.startswith(".") and (p / "state.pt").is_file()
    )


def _write_json_atomic(path: Path, data: dict) -> None:
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(data))
    with open(tmp, "rb+") as f:
        os.fsync(f.fileno())
    os.replace(tmp, path)


def latest(ckpt_dir: Path) -> Path | None:
    """The newest complete checkpoint folder, or None. Falls back to scanning if latest.json is bad."""
    if not ckpt_dir.is_dir():
        return None
    try:
        folder = ckpt_dir / json.loads((ckpt_dir / LATEST).read_text())["path"]
        if (folder / "state.pt").is_file():
            return folder
    except (OSError, ValueError, KeyError):
        pass
    complete = _complete(ckpt_dir)
    return complete[-1] if complete else None


def restore(ckpt_dir: Path, replay_buffer) -> tuple[Path, dict, list[str]] | None:
    """Load the newest readable checkpoint: ``(folder, state, [problems with newer ones])``, or None.

    Raises :class:`CheckpointError` listing every problem when checkpoints exist but none loads.
    """
    if not ckpt_dir.is_dir():
        return None
    problems = []
    for folder in reversed(_complete(ckpt_dir)):
        try:
            replay_buffer.empty()
            return folder, load(folder, replay_buffer), problems
        except CheckpointError as e:
            problems.append(str(e))
    if problems:
        raise CheckpointError("no readable checkpoint: " + "; ".join(problems))
    return None


def load_state(folder: Path) -> dict:
    """Only ``state.pt`` (networks, optimiser, counters) — enough to use a trained policy."""
    try:
        return torch.load(folder / "state.pt", weights_only=True, map_location="cpu")
    except Exception as e:
        raise CheckpointError(f"checkpoint {folder} is unreadable ({type(e).__name__}: {e})") from e


def load(folder: Path, replay_buffer) -> dict:
    """Load ``state.pt`` safely and the replay buffer into ``replay_buffer``; clear error if corrupt."""
    state = load_state(folder)
    try:
        _load_buffer(replay_buffer, folder / "replay.pt")
    except Exception as e:
        raise CheckpointError(f"replay buffer in {folder} is unreadable ({type(e).__name__}: {e})") from e
    return state


def _save_buffer(buffer, path: Path) -> None:
    """The filled transitions in storage order and the writer's cursor: the restored buffer is
    the same ring, so the same indices sample the same transitions (a bitwise resume)."""
    n = len(buffer)
    data = buffer.storage.get(torch.arange(n)).to_dict() if n else None
    torch.save({"n": n, "data": data, "writer": buffer.writer.state_dict()}, path)


def _load_buffer(buffer, path: Path) -> None:
    from tensordict import TensorDict

    saved = torch.load(path, weights_only=True, map_location="cpu")
    if saved["n"]:
        buffer.extend(TensorDict(saved["data"], batch_size=[saved["n"]]).to(buffer.storage.device))
    if "writer" in saved:  # (older checkpoints stored the ring oldest first, without a cursor)
        buffer.writer.load_state_dict(saved["writer"])

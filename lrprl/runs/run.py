"""The run directory: one contract shared by every app (train writes it; explain, report and the
sweep validator read it).

::

    <run>/result.json    status (running | done | diverged | failed | preempted | terminated), final_performance,
                         final_success, eval_curve, frames, config_hash, config, and the robot's
                         entity and action names in the paper's order
    <run>/run.mcap       the MCAP log (lrprl.runs.mcap_log)
    <run>/checkpoints/   the newest two checkpoints (lrprl.runs.checkpoint)
    <run>/actor.pt       a done run's final policy, weights only (small: a study can commit it)
    <run>/.hydra/        Hydra's record of the resolved config

This module owns the layout: runs live at ``<root>/<env>/<net>/<setting tag>/seed<k>``
(:func:`run_path_of`; adaptation sweeps put ``adapted/`` or ``scratch/`` first), so relaunching a
command finds its run again; ``conf/`` names it with one resolver, ``${lrprl.run_dir:}``, and an
ensemble's members are placed by :func:`member_dirs`. Pure Python: no torch, no MuJoCo.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import math
import os
import re
import socket
import time
from contextlib import contextmanager
from pathlib import Path

from lrprl.envs.setting import of_config

RESULT = "result.json"
LOG = "run.mcap"
CHECKPOINTS = "checkpoints"
POLICY = "actor.pt"  # the final policy's weights alone: what lrprl-explain needs of a done run
CRITIC = "critic.pt"  # the final twin critics' weights ({"q1": …, "q2": …}): what the value of a state needs
LOCK = ".lock"
STATUSES = ("running", "done", "diverged", "failed", "preempted", "terminated")
UNHASHED = ("progress", "ensemble")  # config fields that do not change the result
# fields added after runs were made, hashed only when set: at their default, a run made before
# they existed keeps its hash (and resumes)
HASHED_WHEN_SET = {
    ("sac", "target_entropy"): None,
    ("net", "gn_block"): "simplified",
    ("net", "gn_readout"): "global",
    ("net", "gn_identity"): False,
    ("net", "critic"): None,
}


class RunDirConflict(RuntimeError):
    """A run directory already holds a run with another config."""


class RunLocked(RuntimeError):
    """Another trainer holds the run directory."""


@contextmanager
def lock(run_dir):
    """Hold ``<run>/.lock`` (an exclusive ``flock``) while training; the file names the holder.

    The kernel releases the lock when its process dies, however it dies, so a relaunch after a
    kill or a crash takes it over; a second trainer while the first lives gets
    :class:`RunLocked` and must touch nothing. On a shared filesystem the lock is as good as its
    ``flock`` (NFSv4 and Lustre with ``flock`` mounted: across hosts; otherwise per host).
    """
    path = Path(run_dir) / LOCK
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise _locked(run_dir, path) from None
    try:
        os.ftruncate(fd, 0)
        holder = {
            "host": socket.gethostname(),
            "pid": os.getpid(),
            "since": time.strftime("%Y-%m-%dT%H:%M:%S"),
        }
        os.write(fd, json.dumps(holder).encode())
        yield
    finally:
        os.close(fd)  # releases the lock


def _locked(run_dir, path: Path) -> RunLocked:  # naming the holder the lock file records
    holder = path.read_text().strip() or "another process"
    return RunLocked(f"{run_dir} is being trained by {holder}; not starting a second trainer")


def check_unlocked(run_dir) -> None:
    """:class:`RunLocked` if a live trainer holds ``run_dir`` now (before torch loads); writes nothing."""
    path = Path(run_dir) / LOCK
    if not path.is_file():
        return
    fd = os.open(path, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        raise _locked(run_dir, path) from None
    finally:
        os.close(fd)  # (released at once if it was taken)


def plain_config(cfg) -> dict:
    """The resolved config as plain JSON-able data (enums as their names)."""
    from omegaconf import DictConfig, OmegaConf

    if isinstance(cfg, DictConfig):
        return OmegaConf.to_container(cfg, resolve=True, enum_to_str=True, throw_on_missing=True)
    return dict(cfg)


def config_hash(config: dict) -> str:
    """sha256 of the config minus :data:`UNHASHED` fields (and :data:`HASHED_WHEN_SET` ones at
    their default), 16 hex digits."""
    relevant = {k: v for k, v in config.items() if k not in UNHASHED}
    for (group, key), default in HASHED_WHEN_SET.items():
        if isinstance(relevant.get(group), dict) and relevant[group].get(key, default) == default:
            relevant[group] = {k: v for k, v in relevant[group].items() if k != key}
    return hashlib.sha256(json.dumps(relevant, sort_keys=True).encode()).hexdigest()[:16]


def run_path(env: str, net: str, setting_tag: str, seed: int) -> str:
    """``<env>/<net>/<setting tag>/seed<seed>``: where a run lives inside runs/ or a sweep (an env
    given by a gymnasium id such as ``pkg.envs:Arm-v0`` is the folder ``pkg.envs-Arm-v0``)."""
    return f"{env_folder(env)}/{net}/{setting_tag}/seed{seed}"


def env_folder(env: str) -> str:
    """``env`` as one folder name: every character but letters, digits, ``._-`` becomes ``-``."""
    return re.sub(r"[^A-Za-z0-9._-]", "-", env)


def run_path_of(config: dict, origin: bool = False) -> str:
    """A run's place in the layout; ``origin``: under ``adapted/`` (``init_from`` set) or
    ``scratch/``, as the adaptation sweeps lay out their two arms."""
    path = run_path(config["env"]["name"], config["net"]["kind"], of_config(config).tag, config["seed"])
    return f"{'adapted' if config.get('init_from') else 'scratch'}/{path}" if origin else path


def member_dirs(job_dir: Path, config: dict, members: list[dict]) -> dict:
    """Where each run of a job lives (``{seed: dir}``, or ``{(setting, seed): dir}`` for a pack
    of settings): a lone run in the job's own directory. An ensemble's members sit beside it as
    ``<setting tag>/seed<k>`` when that directory is the layout's (``…/<tag>/seed<seed>``: a sweep,
    or the default ``runs/``), else below it (``hydra.run.dir=X`` → ``X/<tag>/seed<k>``)."""
    packed = bool((config.get("ensemble") or {}).get("settings"))

    def key(c):
        return (c["setting"], c["seed"]) if packed else c["seed"]

    job_dir = Path(job_dir)
    if len(members) == 1:
        return {key(members[0]): job_dir}
    in_layout = job_dir.name == f"seed{config['seed']}" and job_dir.parent.name == of_config(config).tag
    root = job_dir.parent.parent if in_layout else job_dir
    return {key(c): root / of_config(c).tag / f"seed{c['seed']}" for c in members}


def read_result(run_dir) -> dict | None:
    """The run's ``result.json``, or None if it is absent or unreadable."""
    try:
        return json.loads((Path(run_dir) / RESULT).read_text())
    except (OSError, ValueError):
        return None


def strict_json(value):
    """``value`` with every non-finite float (a diverged policy's NaN return) as ``None``: JSON
    has no NaN, and a file that holds a bare ``NaN`` is not JSON to other readers."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: strict_json(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [strict_json(v) for v in value]
    return value


def write_result(run_dir, result: dict) -> None:
    """Replace ``result.json`` atomically (strict JSON: :func:`strict_json`)."""
    run_dir = Path(run_dir)
    tmp = run_dir / (RESULT + ".tmp")
    tmp.write_text(json.dumps(strict_json(result), indent=2, allow_nan=False))
    os.replace(tmp, run_dir / RESULT)


def checkpoint_hash(run_dir) -> str | None:
    """The config hash the run's checkpoints were made with (``checkpoints/latest.json``)."""
    try:
        return json.loads((Path(run_dir) / CHECKPOINTS / "latest.json").read_text()).get("config_hash")
    except (OSError, ValueError, AttributeError):
        return None


def has_checkpoints(run_dir) -> bool:
    return any((Path(run_dir) / CHECKPOINTS).glob("*/state.pt"))


def check(run_dir, chash: str) -> dict | None:
    """The previous result of ``run_dir`` if it was made with the same config hash (None if there
    is none, or if it failed before its first checkpoint: nothing to protect then);
    :class:`RunDirConflict` if its result or its checkpoints (a killed run) hold another config."""
    made_with = checkpoint_hash(run_dir)
    if made_with not in (None, chash):
        raise RunDirConflict(
            f"{run_dir} holds checkpoints of a run with a different config (hash {made_with} != {chash}); "
            "refusing to resume it with another. Use another run directory, or delete this one"
        )
    previous = read_result(run_dir)
    if previous and previous.get("config_hash") not in (None, chash):
        if previous.get("status") == "failed" and not has_checkpoints(run_dir):
            return None
        raise RunDirConflict(
            f"{run_dir} already holds a run with a different config (hash {previous['config_hash']} != {chash}); "
            "refusing to mix them. Use another run directory, e.g. for a sweep over other keys "
            "hydra.sweep.subdir='${hydra.job.override_dirname}'"
        )
    return previous


def claim(run_dirs: dict, configs: dict, held) -> tuple[dict, list]:
    """Lock every run directory (one trainer each, :func:`lock`, held by the ``ExitStack``
    ``held``) and sort the runs into the done (``{key: result}``) and those to train
    (``[(key, config, hash, dir)]``)."""
    results, todo = {}, []
    for key, run_dir in run_dirs.items():
        run_dir, chash = Path(run_dir), config_hash(configs[key])
        run_dir.mkdir(parents=True, exist_ok=True)
        held.enter_context(lock(run_dir))
        previous = check(run_dir, chash)  # again, now that it is ours
        if previous and previous.get("status") == "done":
            results[key] = previous
        else:
            todo.append((key, configs[key], chash, run_dir))
    return results, todo


def done_results(job_dir, config: dict, members: list[dict]) -> dict | None:
    """``{run directory: result}`` when every run of the job (``members``,
    :func:`lrprl.runs.config.member_configs`) is done with its own config — nothing to train, told
    without torch (a relaunched sweep's finished jobs end in well under a second) — else None.
    A directory holding another config is :class:`RunDirConflict`, one a live trainer holds
    :class:`RunLocked`, as for training."""
    results, dirs = {}, member_dirs(Path(job_dir), config, members)
    for member, run_dir in zip(members, dirs.values()):
        previous = check(run_dir, config_hash(member))
        if not previous or previous.get("status") != "done":
            for other in dirs.values():  # something to train: not while another trainer holds a run
                check_unlocked(other)
            return None
        results[run_dir] = previous
    return results


def source_run(config: dict) -> tuple[Path, dict]:
    """The trained run an adapting run starts from (``init_from``): ``(its directory, its
    result)``; a ``ValueError`` if it is missing, unfinished or incompatible (another robot, another
    net, or an observation without some entities)."""
    given = Path(config["init_from"])
    source = given
    if not (given / RESULT).is_file():  # a sweep: its standard run of this seed
        source = given / run_path(config["env"]["name"], config["net"]["kind"], "standard", config["seed"])
    result = read_result(source)
    if result is None:
        raise ValueError(f"init_from={given}: no trained run there (looked for {source / RESULT})")
    if result.get("status") != "done":
        raise ValueError(f"init_from={source}: the run is {result.get('status')}, not done")
    theirs, ours = result["config"], config
    for key in ("env", "net"):
        differ = [k for k in ours[key] if k != "max_episode_steps" and theirs[key].get(k) != ours[key][k]]
        if differ:
            raise ValueError(
                f"init_from={source}: its {key} differs ({', '.join(f'{key}.{k}' for k in differ)}); "
                "a run can only adapt a policy of the same robot and net"
            )
    if of_config(theirs).kind == "occlude":
        raise ValueError(
            f"init_from={source}: it observes without {of_config(theirs)}; adapt a run that sees every entity"
        )
    return source, result


def check_output_dir(path, option: str) -> Path:
    """``path`` if the app can create it (or write into it) as a directory, checked before the
    app writes anything anywhere; a ``ValueError`` naming the obstacle otherwise."""
    path = Path(path)
    for parent in [path, *path.parents]:
        if parent.exists():
            if not parent.is_dir():
                raise ValueError(f"{option}={path}: {parent} is a file, not a directory")
            if not os.access(parent, os.W_OK | os.X_OK):
                raise ValueError(f"{option}={path}: {parent} is not writable")
            break
    return path

"""The checks a training config gets before anything is built, torch not loaded: its keys
against the schema (:mod:`lrprl.runs.config`), the ranges its types cannot express, every run's
env names and one network shape, the device."""

from __future__ import annotations

import dataclasses
import difflib
import re
import typing

from lrprl.envs.setting import of_config
from lrprl.runs.config import TrainConfig, member_configs
from lrprl.runs.run import source_run


def check_runs(configs: list[dict]) -> None:
    """A ``ValueError`` unless every run's robot, entity, joint and block-mode names are valid
    and their networks have one shape (an ensemble stacks them)."""
    from lrprl.envs import EnvOptions
    from lrprl.envs.setting import shape_key

    shapes: dict[tuple, list[str]] = {}
    for c in configs:  # (each run's robot, entity, joint and block-mode names checked here)
        graph = EnvOptions.of_config(c).graph
        setting = of_config(c)
        shapes.setdefault(shape_key(graph, setting, c["net"]["kind"]), []).append(str(setting))
    if len(shapes) > 1:
        groups = " | ".join(", ".join(dict.fromkeys(v)) for v in shapes.values())
        raise ValueError(
            f"ensemble.settings mixes network shapes ({groups}); pack only settings of one shape, "
            "as ${lrprl.setting_packs:<env>,<net>} does"
        )


def check_device(name: str) -> None:
    """A ``ValueError`` for a device this machine does not have: a name other than ``auto``,
    ``cpu``, ``cuda`` or ``cuda:N`` (told without torch), or a CUDA device beyond its count
    (torch loads to count them)."""
    if not re.fullmatch(r"auto|cpu|cuda(:\d+)?", name):
        raise ValueError(f"unknown device {name!r}; valid: auto, cpu, cuda, cuda:N")
    if name.startswith("cuda"):
        import torch

        index = int(name.partition(":")[2] or 0)
        if index >= torch.cuda.device_count():
            raise ValueError(
                f"device {name!r} is not available here ({torch.cuda.device_count()} CUDA devices)"
            )


def resolve_device(name: str):
    """``auto`` (CUDA where present), ``cpu``, ``cuda`` or ``cuda:N`` as a ``torch.device``
    (:func:`check_device` first)."""
    check_device(name)
    import torch

    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


def check_job(config: dict) -> list[dict]:
    """Every check a training job's config gets before anything is built, torch not loaded: its
    keys (:func:`check_keys`), ranges (:func:`check_train`), every run's env names and one
    network shape (:func:`check_runs`). Returns the configs of the runs the job trains."""
    check_keys(config, TrainConfig)
    check_train(config)
    runs = member_configs(config)
    check_runs(runs)
    return runs


def check_sources(runs: list[dict]) -> None:
    """Each adapting run's source (``init_from``): there, done, of the same robot and net
    (:func:`~lrprl.runs.run.source_run`) — checked when a launch starts, the sources trained by then."""
    for run in runs:
        if run.get("init_from"):
            source_run(run)


def schema_keys(schema, prefix: str = "") -> dict[str, type]:
    """Every dotted key of a structured config (``sac.alpha_init``, …) and its type."""
    keys = {}
    for f in dataclasses.fields(schema):
        kind = typing.get_type_hints(schema)[f.name]
        keys[prefix + f.name] = kind
        if dataclasses.is_dataclass(kind):
            keys |= schema_keys(kind, f"{prefix}{f.name}.")
    return keys


def check_keys(config: dict, schema) -> None:
    """A ``ValueError`` for a key the schema does not have — one that ``+key=value`` added and
    nothing reads — naming the nearest real key."""
    known = schema_keys(schema)

    def walk(node: dict, prefix: str):
        for key, value in node.items():
            name = prefix + str(key)
            if name not in known:
                near = difflib.get_close_matches(name, list(known), n=1, cutoff=0.6)
                hint = f"; did you mean {near[0]}?" if near else ""
                raise ValueError(f"unknown key {name}: nothing reads it{hint}")
            if isinstance(value, dict) and dataclasses.is_dataclass(known[name]):
                walk(value, name + ".")

    walk(config, "")


def check_train(config: dict) -> None:
    """Ranges the schema's types cannot express; a ``ValueError`` naming the first bad value."""
    b, sac, net, env = config["budget"], config["sac"], config["net"], config["env"]
    rules = [
        (b["total_frames"] >= 1, "budget.total_frames must be >= 1"),
        (
            1 <= b["frames_per_batch"] <= b["total_frames"],
            "budget.frames_per_batch must be in [1, budget.total_frames]",
        ),
        (b["init_random_frames"] >= 0, "budget.init_random_frames must be >= 0"),
        (
            b["eval_every"] >= 0 and b["checkpoint_every"] >= 0,
            "budget.eval_every and checkpoint_every must be >= 0",
        ),
        (b["eval_episodes"] >= 1, "budget.eval_episodes must be >= 1"),
        (b["final_k"] >= 1, "budget.final_k must be >= 1"),
        (
            env["max_episode_steps"] is None or env["max_episode_steps"] >= 1,
            "env.max_episode_steps must be >= 1 (or null)",
        ),
        (sac["batch_size"] >= 1, "sac.batch_size must be >= 1"),
        (sac["buffer_size"] >= sac["batch_size"], "sac.buffer_size must be >= sac.batch_size"),
        (sac["lr"] > 0, "sac.lr must be > 0"),
        (0 < sac["gamma"] <= 1 and 0 < sac["tau"] <= 1, "sac.gamma and sac.tau must be in (0, 1]"),
        (sac["utd"] > 0 and sac["alpha_init"] > 0, "sac.utd and sac.alpha_init must be > 0"),
        (
            len(net["gn_hidden"]) >= 1 and min(net["gn_hidden"]) >= 1,
            "net.gn_hidden must be one or more widths >= 1 (one per GN block), e.g. [256,128]",
        ),
        (
            len(net["mlp_hidden"]) >= 1 and all(w >= 1 for w in net["mlp_hidden"]),
            "net.mlp_hidden must be one or more widths >= 1, e.g. [256,256]",
        ),
        (net.get("gn_readout", "global") in ("global", "joint"), "net.gn_readout must be global or joint"),
        (config["seed"] >= 0 and config["torch_threads"] >= 0, "seed and torch_threads must be >= 0"),
        (config.get("init_buffer", "empty") in ("empty", "keep"), "init_buffer must be empty or keep"),
        (config.get("ensemble", {}).get("size", 1) >= 1, "ensemble.size must be >= 1"),
    ]
    for ok, message in rules:
        if not ok:
            raise ValueError(message)

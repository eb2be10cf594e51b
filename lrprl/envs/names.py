"""The names a run's env is built from — robot, observation kind, occluded entities, blocked
joints, block mode — checked against the robot's model before anything is built or trained.
No torch: the apps check a config with these before their heavy imports (a bad name costs a
second, not the ten that loading torch and TorchRL takes)."""

from __future__ import annotations

from collections.abc import Sequence

from lrprl.envs.entities import EntityGraph, entity_graph
from lrprl.envs.robots import robot_spec
from lrprl.runs.setting import BLOCK_MODES, of_config

OBS_KINDS = ("flat", "graph")


def validate(
    env: str,
    obs: str = "flat",
    occlude: Sequence[str] = (),
    block: Sequence[str] = (),
    block_mode: str = "lock",
    include_rootx: bool = False,
) -> tuple[EntityGraph, tuple[str, ...], tuple[str, ...]]:
    """Check every name before anything runs; raise ``ValueError`` listing the valid ones."""
    graph = entity_graph(robot_spec(env).name, include_rootx)
    if obs not in OBS_KINDS:
        raise ValueError(f"unknown observation kind {obs!r}; valid: {', '.join(OBS_KINDS)}")
    if block_mode not in BLOCK_MODES:
        raise ValueError(f"unknown block mode {block_mode!r}; valid: {', '.join(BLOCK_MODES)}")
    return graph, graph.check_entities(occlude), graph.check_joints(block)


def env_kwargs(config: dict) -> dict:
    """Arguments of :func:`make_env` for a run config (its ``env`` group, net and setting);
    checks every name first."""
    env = config["env"]
    kwargs = dict(
        env=env["name"],
        obs="graph" if config["net"]["kind"] == "gn" else "flat",
        max_episode_steps=env["max_episode_steps"],
        gravity_compensation=env["gravity_compensation"],
        include_rootx=env["include_rootx"],
        **of_config(config).env_kwargs(),
    )
    validate(
        kwargs["env"],
        kwargs["obs"],
        kwargs.get("occlude", ()),
        kwargs.get("block", ()),
        kwargs.get("block_mode", "lock"),
        kwargs["include_rootx"],
    )
    return kwargs

"""Environments of the paper and any MuJoCo robot: the robot registry, the entities derived from
its model, the joint-torque FetchReach, the graph and ablation transforms, the env factory.

The registry, the entities and the env options (:class:`EnvOptions`, checked on construction) load without torch; the TorchRL side
(:func:`make_env`, :func:`make_gym_env`, :func:`batch_envs`) is imported on first use."""

from lrprl.envs.entities import EntityGraph, entity_graph
from lrprl.envs.options import EnvOptions
from lrprl.envs.robots import ROBOTS, Robot, make_gym, robot_spec

__all__ = [
    "ROBOTS",
    "EntityGraph",
    "EnvOptions",
    "Robot",
    "batch_envs",
    "entity_graph",
    "make_env",
    "make_gym",
    "make_gym_env",
    "robot_spec",
]


def __getattr__(name: str):
    if name in ("make_env", "make_gym_env", "batch_envs"):  # TorchRL (and torch) load here, not at import
        from lrprl.envs import factory

        return getattr(factory, name)
    raise AttributeError(f"module 'lrprl.envs' has no attribute {name!r}")

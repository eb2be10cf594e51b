"""Environments of the paper and any MuJoCo robot: the robot registry, the entities derived from
its model, the joint-torque FetchReach, the graph and ablation transforms, the env factory."""

from lrprl.envs.entities import EntityGraph, entity_graph
from lrprl.envs.factory import env_kwargs, make_env, validate
from lrprl.envs.robots import ROBOTS, Robot, make_gym, robot_spec

__all__ = [
    "ROBOTS",
    "EntityGraph",
    "Robot",
    "entity_graph",
    "env_kwargs",
    "make_env",
    "make_gym",
    "robot_spec",
    "validate",
]

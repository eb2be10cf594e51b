"""Environments of the paper: entity specs, the joint-torque FetchReach, the graph and ablation
transforms, the env factory."""

from lrprl.envs.entities import ROBOTS, EntityGraph, entity_graph, robot_spec
from lrprl.envs.factory import env_kwargs, make_env, validate

__all__ = ["ROBOTS", "EntityGraph", "entity_graph", "env_kwargs", "make_env", "robot_spec", "validate"]

"""Environments of the paper: entity specs, the joint-torque FetchReach, the env factory."""

from lrprl.envs.entities import ROBOTS, EntityGraph, entity_graph, robot_spec
from lrprl.envs.factory import make_env, validate

__all__ = ["ROBOTS", "EntityGraph", "entity_graph", "make_env", "robot_spec", "validate"]

"""Environments of the paper and any MuJoCo robot: the robot registry, the entities derived from
its model, the joint-torque FetchReach, the ablation setting, the env options, the graph and
ablation transforms, the env factory.

Nothing loads at ``import lrprl.envs``: each name below imports its module on first use, so the
ablation setting (:mod:`lrprl.envs.setting`, pure Python) serves the analysis without MuJoCo; the
registry, the entities and the env options (:class:`EnvOptions`, checked on construction) load
MuJoCo and gymnasium, not torch; the factory (:func:`make_env`, :func:`make_gym_env`,
:func:`batch_envs`) loads TorchRL.
"""

import importlib

_HOME = {
    "EntityGraph": "entities",
    "entity_graph": "entities",
    "EnvOptions": "options",
    "ROBOTS": "robots",
    "Robot": "robots",
    "make_gym": "robots",
    "robot_spec": "robots",
    "make_env": "factory",
    "make_gym_env": "factory",
    "batch_envs": "factory",
}
__all__ = sorted(_HOME)


def __getattr__(name: str):
    if name in _HOME:
        return getattr(importlib.import_module(f"lrprl.envs.{_HOME[name]}"), name)
    raise AttributeError(f"module 'lrprl.envs' has no attribute {name!r}")

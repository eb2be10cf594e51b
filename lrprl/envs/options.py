"""One run's environment as one object: the robot and its options, the observation kind, the
ablation. Every layer takes it — the config builds it (:meth:`EnvOptions.of_config`), the
factory builds envs from it (:func:`lrprl.envs.make_env`, :func:`~lrprl.envs.make_gym_env`,
:func:`~lrprl.envs.batch_envs`), the registry gets its robot options
(:meth:`EnvOptions.robot_options` → :func:`lrprl.envs.robots.make_gym`).

Constructing one checks every name against the robot's model (no torch: the apps check a
config with it before their heavy imports — a bad name costs a second, not the ten that loading
torch and TorchRL takes); what is built from it is not checked again.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from lrprl.envs.entities import EntityGraph, entity_graph
from lrprl.envs.robots import check_options, robot_spec
from lrprl.envs.setting import BLOCK_MODES, of_config

OBS_KINDS = ("flat", "graph")


@dataclass(frozen=True)
class EnvOptions:
    """The env of a run.

    Attributes:
        robot: a registry robot (by name or gymnasium id) or any gymnasium MuJoCo id.
        obs: ``flat`` (``"observation"``) or ``graph`` (adds the ``"graph"`` keys of ``ToGraph``).
        occlude: entities whose dims are removed from the observation.
        block: joints (action elements, by entity name) that are blocked.
        block_mode: ``lock`` (range locked in the model at the joint's reset angle: broken where
            it stands), ``lock_at_zero`` (locked at 0, as the authors' code) or ``zero_torque``
            (their action element is sent as 0).
        max_episode_steps: override the gymnasium time limit (e.g. the authors' 200-step Walker).
        gravity_compensation: FetchReachJoint only; MuJoCo ``gravcomp`` on the arm bodies.
        include_rootx: locomotion robots; the root also observes its absolute position (Walker2d:
            the authors' 18-dim observation; torso edge ``[x, z, θ, ẋ, ż, θ̇]``).
    """

    robot: str
    obs: str = "flat"
    occlude: tuple[str, ...] = ()
    block: tuple[str, ...] = ()
    block_mode: str = "lock"
    max_episode_steps: int | None = None
    gravity_compensation: bool = False
    include_rootx: bool = False

    def __post_init__(self):
        """Check every name; raise ``ValueError`` listing the valid ones."""
        check_options(robot_spec(self.robot), include_rootx=self.include_rootx,
                      gravity_compensation=self.gravity_compensation)  # fmt: skip
        if self.obs not in OBS_KINDS:
            raise ValueError(f"unknown observation kind {self.obs!r}; valid: {', '.join(OBS_KINDS)}")
        if self.block_mode not in BLOCK_MODES:
            raise ValueError(f"unknown block mode {self.block_mode!r}; valid: {', '.join(BLOCK_MODES)}")
        graph = self.graph
        object.__setattr__(self, "occlude", graph.check_entities(self.occlude))
        object.__setattr__(self, "block", graph.check_joints(self.block))

    @classmethod
    def of(cls, env: EnvOptions | str, **fields) -> EnvOptions:
        """``env`` itself, ``env`` with ``fields`` replaced, or a robot's name with ``fields``."""
        if isinstance(env, EnvOptions):
            return dataclasses.replace(env, **fields) if fields else env
        return cls(env, **fields)

    @classmethod
    def of_config(cls, config: dict) -> EnvOptions:
        """The env of a run config (plain dict: its ``env`` group, its net and its setting)."""
        env = config["env"]
        return cls(
            env["name"],
            obs="graph" if config["net"]["kind"] == "gn" else "flat",
            max_episode_steps=env.get("max_episode_steps"),
            gravity_compensation=bool(env.get("gravity_compensation", False)),
            include_rootx=bool(env.get("include_rootx", False)),
            **of_config(config).env_kwargs(),
        )

    @property
    def graph(self) -> EntityGraph:
        """The robot's whole entity graph (occluded entities included)."""
        return entity_graph(robot_spec(self.robot).name, self.include_rootx)

    def robot_options(self) -> dict:
        """The registry's options of the robot (:func:`lrprl.envs.robots.make_gym`'s keywords)."""
        return {
            "include_rootx": self.include_rootx,
            "gravity_compensation": self.gravity_compensation,
            "max_episode_steps": self.max_episode_steps,
        }

    def without_setting(self) -> EnvOptions:
        """The same env with no ablation: what members of one batched env must share."""
        return dataclasses.replace(self, occlude=(), block=(), block_mode="lock")

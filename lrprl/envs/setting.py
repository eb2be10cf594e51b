"""The ablation setting of a run (paper §4.2): the standard agent, an occlusion or a blocking.

A setting is written ``standard``, ``occlude:<entity>[+<entity>…]`` or ``block:<joint>[+<joint>…]``
(the ``setting=`` override, report rows, figure labels) and lives in run directories under its
*tag*: ``standard``, ``occlude-<entity>[+…]``, ``block-<mode>-<joint>[+…]``. The kinds of ablation
are declared once, in :data:`KINDS`: the validator, the env factory's arguments, the report's
labels and the generated sweep lists all read it. A new kind is one entry here plus its transform
in :mod:`lrprl.envs.transforms` (and its keyword in :func:`lrprl.envs.make_env`).

Pure Python: no torch, no MuJoCo (the report reads settings without either).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

STANDARD = "standard"
BLOCK_MODES = ("lock", "lock_at_zero", "zero_torque")


@dataclass(frozen=True)
class AblationKind:
    """One kind of ablation: what it acts on and how the env factory is told."""

    name: str  # occlude | block
    target: str  # "entity" | "joint": what the names are
    label: str  # "occlusion" | "blocking": in the report
    graph_names: str  # the EntityGraph attribute listing the valid targets, in the paper's order
    check: str  # the EntityGraph method that checks names (raising with the valid ones)
    env_arg: str  # the make_env keyword that receives the names
    recorded: str  # the key of the names in result.json and relevance.json
    importance: str  # the key of the matching LRP importance in relevance.json


KINDS: dict[str, AblationKind] = {
    k.name: k
    for k in (
        AblationKind(
            "occlude",
            "entity",
            "occlusion",
            "entities",
            "check_entities",
            "occlude",
            "entities",
            "entity_importance",
        ),
        AblationKind(
            "block",
            "joint",
            "blocking",
            "action_names",
            "check_joints",
            "block",
            "actions",
            "joint_importance",
        ),
    )
}


@dataclass(frozen=True)
class Setting:
    """``kind`` (``standard`` or a :data:`KINDS` key), the ``names`` it acts on, and the blocking
    ``mode`` (only part of a blocking's identity)."""

    kind: str = STANDARD
    names: tuple[str, ...] = ()
    mode: str = "lock"

    def __post_init__(self):
        if self.kind != STANDARD and self.kind not in KINDS:
            raise ValueError(f"unknown ablation kind {self.kind!r}; valid: {', '.join([STANDARD, *KINDS])}")
        if (self.kind == STANDARD) != (not self.names):
            raise ValueError(
                f"{self.kind}: " + ("takes no names" if self.kind == STANDARD else "needs at least one name")
            )
        if self.mode not in BLOCK_MODES:
            raise ValueError(f"unknown block mode {self.mode!r}; valid: {', '.join(BLOCK_MODES)}")
        if self.kind != "block":
            object.__setattr__(self, "mode", "lock")  # the mode is no part of other settings

    @classmethod
    def parse(cls, text: str, mode: str = "lock") -> Setting:
        """``standard`` | ``occlude:<entity>[+<entity>…]`` | ``block:<joint>[+…]``."""
        if text == STANDARD:
            return cls()
        kind, _, names = str(text).partition(":")
        if kind not in KINDS or not names:
            raise ValueError(
                f"bad setting {text!r}; use {STANDARD}, "
                + " or ".join(f"{k}:<{a.target}>[+<{a.target}>]" for k, a in KINDS.items())
            )
        return cls(kind, tuple(names.split("+")), mode)

    @classmethod
    def from_tag(cls, tag: str) -> Setting:
        """The inverse of :attr:`tag`."""
        if tag == STANDARD:
            return cls()
        kind, _, rest = tag.partition("-")
        mode = "lock"
        if kind == "block":  # block-<mode>-<joints>: no mode has a "-"
            mode, _, rest = rest.partition("-")
        return cls(kind, tuple(rest.split("+")), mode)

    def __str__(self) -> str:
        return STANDARD if self.kind == STANDARD else f"{self.kind}:{'+'.join(self.names)}"

    @property
    def tag(self) -> str:
        """The run-directory name: ``standard``, ``occlude-torso``, ``block-lock-foot+leg``."""
        if self.kind == STANDARD:
            return STANDARD
        prefix = f"block-{self.mode}" if self.kind == "block" else self.kind
        return f"{prefix}-{'+'.join(self.names)}"

    @property
    def ablation(self) -> AblationKind | None:
        return KINDS.get(self.kind)

    def env_kwargs(self) -> dict:
        """The :func:`lrprl.envs.make_env` arguments of this setting."""
        if self.kind == STANDARD:
            return {}
        kwargs = {self.ablation.env_arg: list(self.names)}
        if self.kind == "block":
            kwargs["block_mode"] = self.mode
        return kwargs

    def validate(self, graph) -> Setting:
        """Check the names against a robot's :class:`~lrprl.envs.entities.EntityGraph`; raise
        ``ValueError`` listing the valid ones."""
        if self.kind != STANDARD:
            getattr(graph, self.ablation.check)(self.names)
        return self

    def order(self, graph_names: dict[str, Iterable[str]] | None = None) -> tuple:
        """Sort key as in the paper's figures: standard, then each kind in :data:`KINDS` order,
        targets in the robot's order (``graph_names``: kind → names, e.g. from a run's record)."""
        if self.kind == STANDARD:
            return (0, 0, str(self))
        names = list((graph_names or {}).get(self.kind, ()))
        first = self.names[0]
        return (
            1 + list(KINDS).index(self.kind),
            names.index(first) if first in names else len(names),
            str(self),
        )


def of_config(config: dict) -> Setting:
    """A run's setting: from ``setting`` when given, else from the ``ablation`` group."""
    ablation = config["ablation"]
    kind = str(ablation["kind"])
    mode = str(ablation.get("mode", "lock"))
    if config.get("setting"):
        if kind != STANDARD:
            raise ValueError("give either setting=... or ablation=..., not both")
        return Setting.parse(config["setting"], mode)
    if kind == STANDARD:
        return Setting()
    names = ablation["entities"] if kind == "occlude" else ablation["joints"]
    if not names:
        field = "entities" if kind == "occlude" else "joints"
        raise ValueError(f"ablation={kind} needs ablation.{field}=[...]")
    return Setting(kind, tuple(names), mode)


def all_settings(graph, mode: str = "lock") -> list[Setting]:
    """``standard`` + every single-target setting of every kind: the paper's evaluation sweep."""
    out = [Setting()]
    for kind in KINDS.values():
        out += [Setting(kind.name, (n,), mode) for n in getattr(graph, kind.graph_names)]
    return out


def packs(graph, net: str, mode: str = "lock") -> list[list[Setting]]:
    """:func:`all_settings` grouped so that every group's networks have one shape, the condition
    for training them as one ensemble (:mod:`lrprl.sac` stacks their parameters).

    MLP: settings whose flat observation keeps the same number of dims (standard with every
    blocking; the occlusions by how many dims they remove). GN: standard with every blocking (one
    graph); each occlusion alone (its graph loses an edge, or the goal, and the aggregation with it).
    """
    groups: dict[tuple, list[Setting]] = {}
    for setting in all_settings(graph, mode):
        groups.setdefault(shape_key(graph, setting, net), []).append(setting)
    return list(groups.values())


def shape_key(graph, setting: Setting, net: str) -> tuple:
    """Equal for two settings exactly when their networks have one shape (:func:`packs`)."""
    occluded = setting.kind == "occlude"
    if net == "mlp":
        return ("obs_dim", (graph.without(setting.names) if occluded else graph).obs_dim)
    return ("graph", tuple(sorted(setting.names)) if occluded else ())

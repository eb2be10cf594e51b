"""What the paper reads off its Figure 1 heatmaps, read off ours: for every action, the entity it
relies on most, whether that is the task's anchor entity — the goal (FetchReach: "the goal column
is the highest"), or, for a robot without one, its root body (Walker2d: "the torso column") — and,
the anchor set aside, whether it is the action's own joint (the heatmap's diagonal). Over several
explained agents, :func:`count_readings` says how many of them show each reading on their own (a
seed-mean heatmap can show a reading that few seeds share).

The heatmap is ``|R|`` per action divided by that action's maximum (:func:`lrprl.lrp.heatmap`),
rows = actions, columns = entities; an action's own joint is the entity of the same name.
"""

from __future__ import annotations

GOAL = "goal"


def anchor_of(entities) -> str:
    """The goal where the task has one, else the root body (the first entity: Walker2d's torso)."""
    return GOAL if GOAL in entities else list(entities)[0]


def read_heatmap(heatmap, actions, entities) -> dict:
    """``{"top": {action: entity}, "<anchor>_top": [actions], "own_joint_top": [actions],
    "top_without_<anchor>": {action: entity}}``, the anchor :func:`anchor_of` (``goal_top``,
    ``top_without_goal`` on FetchReach; ``torso_top``, ``top_without_torso`` on Walker2d)."""
    entities, anchor = list(entities), anchor_of(entities)
    top, without_anchor, own = {}, {}, []
    for action, row in zip(actions, heatmap):
        ranked = sorted(range(len(entities)), key=lambda i: -row[i])
        top[action] = entities[ranked[0]]
        rest = [entities[i] for i in ranked if entities[i] != anchor]
        without_anchor[action] = rest[0]
        if rest[0] == action:
            own.append(action)
    return {
        "top": top,
        f"top_without_{anchor}": without_anchor,
        "own_joint_top": own,
        f"{anchor}_top": [a for a, e in top.items() if e == anchor],
    }


def _anchor(reading: dict) -> str:
    return next(k.removeprefix("top_without_") for k in reading if k.startswith("top_without_"))


def describe(reading: dict, actions) -> list[str]:
    """The reading as lines for a terminal or a README."""

    def count(which: str, found: list, instead: dict) -> str:
        off = ", ".join(f"{a}: {instead[a]}" for a in actions if a not in found)
        return f"{which} for {len(found)}/{len(actions)} actions" + (f" (not for {off})" if off else "")

    anchor = _anchor(reading)
    return [
        count(f"{anchor} the top entity", reading[f"{anchor}_top"], reading["top"]),
        count(f"own joint the top non-{anchor} entity", reading["own_joint_top"], reading[f"top_without_{anchor}"]),
    ]  # fmt: skip


def count_readings(heatmaps, entity_importances, joint_importances, actions, entities, top_k=3):
    """How many of the agents (one heatmap ``[A, C]`` and importances each) show each reading::

        {"agents": n,
         "<anchor>_top":  {action: k},  # the anchor (goal, or root body) is the action's top entity
         "own_joint_top": {action: k},  # the anchor aside, its own joint is (the diagonal)
         "top_entity":    {entity: k},  # the entity of highest entity importance
         "top_joints":    {joint: k}}   # among the ``top_k`` highest joint importances

    (every name is a key, 0 where no agent has it). ``top_joints`` is the paper's "critical
    joints" reading (its Figure 2/3 action importance)."""
    anchor = anchor_of(entities)
    readings = [read_heatmap(h, actions, entities) for h in heatmaps]
    counts = {"agents": len(readings)}
    counts[f"{anchor}_top"] = {a: sum(a in r[f"{anchor}_top"] for r in readings) for a in actions}
    counts["own_joint_top"] = {a: sum(a in r["own_joint_top"] for r in readings) for a in actions}
    tops = [entities[max(range(len(entities)), key=lambda i: imp[i])] for imp in entity_importances]
    counts["top_entity"] = {e: tops.count(e) for e in entities}
    ranked = [sorted(range(len(actions)), key=lambda i: -imp[i])[:top_k] for imp in joint_importances]
    counts["top_joints"] = {a: sum(i in r for r in ranked) for i, a in enumerate(actions)}
    return counts


def describe_counts(counts: dict, top_k: int = 3) -> list[str]:
    """The per-agent counts as lines: ``name k/n`` for every name, highest first."""
    n = counts["agents"]
    anchor = next(k.removesuffix("_top") for k in counts if k.endswith("_top") and k != "own_joint_top")
    what = {
        f"{anchor}_top": f"{anchor} the top entity",
        "own_joint_top": f"own joint the top non-{anchor} entity",
        "top_entity": "the most important entity",
        "top_joints": f"among the {top_k} most important joints",
    }
    lines = []
    for key, words in what.items():
        ranked = sorted(counts[key].items(), key=lambda kv: -kv[1])
        lines.append(f"{words}: " + ", ".join(f"{name} {k}/{n}" for name, k in ranked))
    return lines

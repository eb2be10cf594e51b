"""What the paper reads off its Figure 1 heatmap, read off ours: for every action, the entity it
relies on most, whether that is the goal, and — the goal set aside — whether it is the action's
own joint (the heatmap's diagonal). Over several explained agents, :func:`count_readings` says
how many of them show each reading on their own (a seed-mean heatmap can show a reading that
few seeds share).

The heatmap is ``|R|`` per action divided by that action's maximum (:func:`lrprl.lrp.heatmap`),
rows = actions, columns = entities; an action's own joint is the entity of the same name.
"""

from __future__ import annotations


def read_heatmap(heatmap, actions, entities, goal: str = "goal") -> dict:
    """``{"top": {action: entity}, "goal_top": [actions], "own_joint_top": [actions],
    "top_without_goal": {action: entity}}`` (the goal keys only where there is a goal entity)."""
    entities = list(entities)
    top, without_goal, own = {}, {}, []
    for action, row in zip(actions, heatmap):
        ranked = sorted(range(len(entities)), key=lambda i: -row[i])
        top[action] = entities[ranked[0]]
        rest = [entities[i] for i in ranked if entities[i] != goal]
        without_goal[action] = rest[0]
        if rest[0] == action:
            own.append(action)
    reading = {"top": top, "top_without_goal": without_goal, "own_joint_top": own}
    if goal in entities:
        reading["goal_top"] = [a for a, e in top.items() if e == goal]
    return reading


def describe(reading: dict, actions) -> list[str]:
    """The reading as lines for a terminal or a README."""

    def count(which: str, found: list, instead: dict) -> str:
        off = ", ".join(f"{a}: {instead[a]}" for a in actions if a not in found)
        return f"{which} for {len(found)}/{len(actions)} actions" + (f" (not for {off})" if off else "")

    lines = []
    if "goal_top" in reading:
        lines.append(count("goal the top entity", reading["goal_top"], reading["top"]))
    lines.append(
        count("own joint the top non-goal entity", reading["own_joint_top"], reading["top_without_goal"])
    )
    return lines


def count_readings(heatmaps, entity_importances, joint_importances, actions, entities, goal="goal", top_k=3):
    """How many of the agents (one heatmap ``[A, C]`` and importances each) show each reading::

        {"agents": n,
         "goal_top":      {action: k},  # the goal is the action's top entity
         "own_joint_top": {action: k},  # the goal aside, its own joint is (the diagonal)
         "top_entity":    {entity: k},  # the entity of highest entity importance
         "top_joints":    {joint: k}}   # among the ``top_k`` highest joint importances

    (``goal_top`` only where there is a goal entity; every name is a key, 0 where no agent has it).
    ``top_joints`` is the paper's "critical joints" reading (its Figure 2/3 action importance)."""
    readings = [read_heatmap(h, actions, entities, goal) for h in heatmaps]
    counts = {"agents": len(readings)}
    if goal in entities:
        counts["goal_top"] = {a: sum(a in r["goal_top"] for r in readings) for a in actions}
    counts["own_joint_top"] = {a: sum(a in r["own_joint_top"] for r in readings) for a in actions}
    tops = [entities[max(range(len(entities)), key=lambda i: imp[i])] for imp in entity_importances]
    counts["top_entity"] = {e: tops.count(e) for e in entities}
    ranked = [sorted(range(len(actions)), key=lambda i: -imp[i])[:top_k] for imp in joint_importances]
    counts["top_joints"] = {a: sum(i in r for r in ranked) for i, a in enumerate(actions)}
    return counts


def describe_counts(counts: dict, top_k: int = 3) -> list[str]:
    """The per-agent counts as lines: ``name k/n`` for every name, highest first."""
    n = counts["agents"]
    what = {
        "goal_top": "goal the top entity",
        "own_joint_top": "own joint the top non-goal entity",
        "top_entity": "the most important entity",
        "top_joints": f"among the {top_k} most important joints",
    }
    lines = []
    for key, words in what.items():
        if key in counts:
            ranked = sorted(counts[key].items(), key=lambda kv: -kv[1])
            lines.append(f"{words}: " + ", ".join(f"{name} {k}/{n}" for name, k in ranked))
    return lines

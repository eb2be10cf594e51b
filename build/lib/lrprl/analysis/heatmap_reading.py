"""What the paper reads off its Figure 1 heatmap, read off ours: for every action, the entity it
relies on most, whether that is the goal, and — the goal set aside — whether it is the action's
own joint (the heatmap's diagonal).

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

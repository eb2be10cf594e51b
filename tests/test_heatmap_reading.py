"""lrprl.analysis.heatmap_reading: the paper's Figure 1 readings (goal or torso column, diagonal)."""

import pytest

from lrprl.analysis.heatmap_reading import count_readings, describe, describe_counts, read_heatmap

pytestmark = pytest.mark.fast


def test_the_goal_column_and_the_diagonal_are_read_per_action():
    actions, entities = ["a", "b", "c"], ["a", "b", "c", "goal"]
    heat = [
        [0.5, 0.1, 0.0, 1.0],  # goal top, then its own joint
        [0.2, 1.0, 0.1, 0.3],  # own joint top
        [0.0, 1.0, 0.2, 0.4],  # b top: off the diagonal
    ]
    r = read_heatmap(heat, actions, entities)
    assert r["top"] == {"a": "goal", "b": "b", "c": "b"} and r["goal_top"] == ["a"]
    assert r["own_joint_top"] == ["a", "b"] and r["top_without_goal"]["c"] == "b"
    lines = describe(r, actions)
    assert lines[0] == "goal the top entity for 1/3 actions (not for b: b, c: b)"
    assert lines[1] == "own joint the top non-goal entity for 2/3 actions (not for c: b)"


def test_without_a_goal_the_anchor_is_the_root_body():
    """Walker2d's reading: the torso column, then the diagonal with the torso set aside."""
    actions, entities = ["thigh", "leg"], ["torso", "thigh", "leg"]
    heat = [[1.0, 0.6, 0.2], [0.9, 0.3, 1.0]]  # torso top for thigh; leg on its own joint
    r = read_heatmap(heat, actions, entities)
    assert "goal_top" not in r and r["torso_top"] == ["thigh"] and r["own_joint_top"] == ["thigh", "leg"]
    assert describe(r, actions) == [
        "torso the top entity for 1/2 actions (not for leg: leg)",
        "own joint the top non-torso entity for 2/2 actions",
    ]
    c = count_readings([heat, heat], [[1.0, 0.5, 0.5]] * 2, [[1.0, 0.5]] * 2, actions, entities, top_k=1)
    assert c["torso_top"] == {"thigh": 2, "leg": 0} and "goal_top" not in c
    assert describe_counts(c, top_k=1)[:2] == [
        "torso the top entity: thigh 2/2, leg 0/2",
        "own joint the top non-torso entity: thigh 2/2, leg 2/2",
    ]


def test_how_many_agents_show_each_reading_is_counted_on_their_own_heatmaps():
    actions, entities = ["a", "b"], ["a", "b", "goal"]
    heats = [
        [[0.2, 0.1, 1.0], [0.1, 1.0, 0.5]],  # goal top for a; b on its own joint; a's own joint
        [[0.1, 0.3, 1.0], [0.9, 0.2, 1.0]],  # goal top for both; neither on its own joint
        [[1.0, 0.1, 0.2], [0.3, 0.4, 1.0]],  # a on its own joint; goal top for b, then its own
    ]
    entity_imp = [[0.1, 1.0, 0.5], [0.2, 0.1, 1.0], [0.3, 0.2, 1.0]]
    joint_imp = [[1.0, 0.5], [0.2, 1.0], [1.0, 0.9]]
    c = count_readings(heats, entity_imp, joint_imp, actions, entities, top_k=1)
    assert c["agents"] == 3
    assert c["goal_top"] == {"a": 2, "b": 2}
    assert c["own_joint_top"] == {"a": 2, "b": 2}
    assert c["top_entity"] == {"a": 0, "b": 1, "goal": 2}
    assert c["top_joints"] == {"a": 2, "b": 1}
    lines = describe_counts(c, top_k=1)
    assert lines[0] == "goal the top entity: a 2/3, b 2/3"
    assert lines[2] == "the most important entity: goal 2/3, b 1/3, a 0/3"
    assert lines[3] == "among the 1 most important joints: a 2/3, b 1/3"

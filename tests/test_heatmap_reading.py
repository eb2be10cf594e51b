"""lrprl.analysis.heatmap_reading: the paper's Figure 1 readings (goal column, diagonal)."""

import pytest

from lrprl.analysis.heatmap_reading import describe, read_heatmap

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
    assert "goal_top" not in read_heatmap([[1.0, 0.5]], ["a"], ["a", "b"])  # a robot without a goal

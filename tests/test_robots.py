"""Every robot beyond the paper's two, end to end: Hopper, HalfCheetah, Ant (the registry) and a
robot of the user's own (by gymnasium id, tests/robots/). A few hundred frames of GN-SAC for the
standard env, one occlusion and one blocking, packed and laid out as a sweep packs and lays them; LRP of the sweep;
the report of it — in process, by what lrprl-train, lrprl-explain and lrprl-report call (their
command lines are tested in test_sweeps, test_explain and test_install)."""

import pytest
from helpers import CRAWLER, config

from lrprl.analysis.report import report
from lrprl.envs import ROBOTS, entity_graph
from lrprl.explain.relevance import explain
from lrprl.runs.run import plain_config, run_path_of
from lrprl.sac import train

NEW = [r for r in ROBOTS if r not in ("walker2d", "fetch_reach")] + [CRAWLER]


@pytest.mark.parametrize("robot", NEW)
def test_a_robot_trains_explains_occludes_blocks_and_reports(robot, tmp_path):
    graph = entity_graph(robot)
    occluded, blocked = graph.entities[-1], graph.action_names[0]
    sweep = tmp_path / "sweep"
    settings = ["standard", f"occlude:{occluded}", f"block:{blocked}"]
    env = ["env=gym", f"env.name={robot}"] if robot == CRAWLER else [f"env={robot}"]  # conf/env/<robot>.yaml
    # as a sweep packs them (lrprl.runs.resolvers.setting_packs): standard and the blocking together,
    # the occlusion (another graph) alone
    for pack in (settings[::2], settings[1:2]):
        dirs = {}
        for setting in pack:
            cfg = config(*env, "net=gn", "env.max_episode_steps=50", f"setting={setting}")
            dirs[(setting, 0)] = sweep / run_path_of(plain_config(cfg))
        for (setting, _), result in train(config(*env, "net=gn", "env.max_episode_steps=50"), dirs).items():
            assert result["status"] == "done" and result["frames"] == 400
            assert result["config"]["setting"] == setting

    relevance = explain([sweep], tmp_path / "explain", episodes=1, log_to_runs=False)
    assert relevance["entities"] == list(graph.entities) and relevance["actions"] == list(graph.action_names)
    # the standard and blocked runs (an occluded run observes another input: explained apart)
    assert len(relevance["per_run"]) == 2 and relevance["reading"]

    report([sweep], tmp_path / "report", tmp_path / "explain" / "relevance.json")
    md = (tmp_path / "report" / "report.md").read_text()
    assert f"occlude:{occluded}" in md and f"block:{blocked}" in md and "| standard | 1 |" in md

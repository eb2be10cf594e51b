"""Every robot beyond the paper's two, end to end through the command-line tools, as a user runs
them: Hopper, HalfCheetah, Ant (the registry) and a robot of the user's own (by gymnasium id,
tests/robots/). A few hundred frames of GN-SAC for the standard env, one occlusion and one
blocking; lrprl-explain of the sweep; lrprl-report of it."""

import json
import os
import subprocess
import sys

import pytest
from helpers import CRAWLER, TINY

from lrprl.envs import ROBOTS, entity_graph

BIN = os.path.dirname(sys.executable)
NEW = [r for r in ROBOTS if r not in ("walker2d", "fetch_reach")] + [CRAWLER]


def tool(name, *args):
    proc = subprocess.run([os.path.join(BIN, name), *args], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    return proc


@pytest.mark.parametrize("robot", NEW)
def test_a_robot_trains_explains_occludes_blocks_and_reports(robot, tmp_path):
    graph = entity_graph(robot)
    occluded, blocked = graph.entities[-1], graph.action_names[0]
    sweep = tmp_path / "sweep"
    settings = f"standard,occlude:{occluded},block:{blocked}"
    env = ["env=gym", f"env.name={robot}"] if robot == CRAWLER else [f"env={robot}"]  # conf/env/<robot>.yaml
    tool("lrprl-train", "-m", *TINY, *env, "net=gn", "env.max_episode_steps=50",
         f"setting={settings}", f"hydra.sweep.dir={sweep}")  # fmt: skip
    results = [json.loads(p.read_text()) for p in sweep.rglob("result.json")]
    assert sorted(r["config"]["setting"] for r in results) == sorted(settings.split(","))
    assert all(r["status"] == "done" and r["frames"] == 400 for r in results)

    explained = tool(
        "lrprl-explain", f"runs=[{sweep}]", "episodes=1", "log_to_runs=false", f"out={tmp_path / 'explain'}"
    )
    relevance = json.loads((tmp_path / "explain" / "relevance.json").read_text())
    assert relevance["entities"] == list(graph.entities) and relevance["actions"] == list(graph.action_names)
    # the standard and blocked runs (an occluded run observes another input: explained apart)
    assert len(relevance["per_run"]) == 2 and "heatmap:" in explained.stdout

    tool(
        "lrprl-report",
        f"sweeps=[{sweep}]",
        f"relevance={tmp_path / 'explain' / 'relevance.json'}",
        f"out={tmp_path / 'report'}",
    )
    md = (tmp_path / "report" / "report.md").read_text()
    assert f"occlude:{occluded}" in md and f"block:{blocked}" in md and "| standard | 1 |" in md

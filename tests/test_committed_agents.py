"""Committed trained agents (``docs/results/<study>/<agents>/seed*/``: result.json + actor.pt):
``lrprl-explain`` over them, without training, gives back their committed explanation
(``<agents>_explained/relevance.json``) — what ``make explain-agents`` does on a fresh clone."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
EXPLAINED = sorted(p.parent for p in ROOT.glob("docs/results/*/*_explained/relevance.json"))


@pytest.mark.parametrize("explained", EXPLAINED, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_committed_agents_explain_again_to_their_committed_relevance(explained, tmp_path):
    committed = json.loads((explained / "relevance.json").read_text())
    agents = explained.parent / explained.name.removesuffix("_explained")
    assert sorted(p.name for p in agents.glob("seed*/actor.pt")), agents  # weights alone, no checkpoints
    assert not list(agents.rglob("checkpoints"))
    episodes = committed["per_run"][0]["steps"] // 50  # FetchReachJoint: 50 steps an episode
    cmd = [
        os.path.join(os.path.dirname(sys.executable), "lrprl-explain"),
        f"runs=[{agents.relative_to(ROOT)}]",
        f"episodes={episodes}",
        "log_to_runs=false",
        "training=false",
        f"out={tmp_path}",
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    again = json.loads((tmp_path / "relevance.json").read_text())
    assert [r["run_dir"] for r in again["per_run"]] == [r["run_dir"] for r in committed["per_run"]]
    for key in ("relevance", "heatmap", "entity_importance", "joint_importance"):
        np.testing.assert_allclose(again[key], committed[key], rtol=1e-5, atol=1e-9, err_msg=key)
    assert again["reading"] == committed["reading"]
    assert "heatmap: goal the top entity" in proc.stdout

"""Committed trained agents (``docs/results/<study>/<agents>/seed*/``: result.json + actor.pt):
``lrprl-explain`` over them, without training, gives back their committed explanation
(``<agents>_explained/relevance.json``) — what ``make explain-agents`` does on a fresh clone —
on this CPU's matmul kernels and on MKL's other code paths (``MKL_CBWR``: what another x86-64
CPU runs). Explanations are float64 (lrprl.explain.relevance.explain_policy): measured, the re-explained
relevance moves by at most 6.5e-10 (relative) between the native, COMPATIBLE and AVX2 paths (in
float32 it moved by up to 1 %: a float32 policy's episodes diverge between kernels), so
``rtol=1e-7`` leaves a margin of 150."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from lrprl.analysis.heatmap_reading import anchor_of

ROOT = Path(__file__).resolve().parents[1]
EXPLAINED = sorted(p.parent for p in ROOT.glob("docs/results/*/*_explained/relevance.json"))
# the same agents explained with the other sign convention (sign=abs: mean |R|) beside some of them
EXPLAINED += sorted(p.parent for p in ROOT.glob("docs/results/*/*_explained/sign_abs/relevance.json"))


MLP = [e for e in EXPLAINED if e.name.startswith("mlp")]  # the ones a float32 rollout was sensitive for
# MKL reads MKL_CBWR when it loads: one fresh interpreter per forced path explains every MLP agent set
FORCED = """
import sys
from pathlib import Path
from lrprl.explain.relevance import explain
for agents, out in zip(sys.argv[2::2], sys.argv[3::2]):
    explain([Path(agents)], Path(out), int(sys.argv[1]), log_to_runs=False)
"""


@pytest.mark.parametrize("explained", EXPLAINED, ids=lambda e: str(e.relative_to(ROOT / "docs/results")))
def test_committed_agents_explain_again_to_their_committed_relevance(explained, tmp_path, monkeypatch):
    """On this process's MKL path (native unless MKL_CBWR is set), through the app's own code."""
    committed, agents = _committed(explained)
    monkeypatch.chdir(ROOT)  # (the run directories as the committed file names them)
    out = _explain_here(agents.relative_to(ROOT), committed["episodes"], tmp_path, committed["sign"])
    _same_explanation(json.loads((tmp_path / "relevance.json").read_text()), committed)
    anchor = anchor_of(committed["entities"])  # the goal, or Walker2d's torso
    assert f"seeds: {anchor} the top entity" in out
    assert f"heatmap: {anchor} the top entity" in out


@pytest.mark.parametrize("mkl_path", ["COMPATIBLE", "AVX2"])
def test_committed_mlp_agents_explain_again_to_their_committed_relevance_on_mkls_other_paths(
    mkl_path, tmp_path
):
    """What another x86-64 CPU runs: every MLP agent set re-explained with MKL forced onto a path."""
    sets = {e: (_committed(e), tmp_path / e.parent.name / e.name) for e in MLP}
    (episodes,) = {committed["episodes"] for (committed, _), _ in sets.values()}
    args = [str(a) for (_, agents), out in sets.values() for a in (agents.relative_to(ROOT), out)]
    env = {k: v for k, v in os.environ.items() if k != "MKL_CBWR"} | {"MKL_CBWR": mkl_path}
    proc = subprocess.run(
        [sys.executable, "-c", FORCED, str(episodes), *args],
        capture_output=True, text=True, timeout=600, cwd=ROOT, env=env,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stdout + proc.stderr
    for (committed, _), out in sets.values():
        _same_explanation(json.loads((out / "relevance.json").read_text()), committed)


def _committed(explained: Path) -> tuple[dict, Path]:
    """The committed explanation and its agents (their weights alone, no checkpoints)."""
    folder = explained.parent if explained.name == "sign_abs" else explained
    agents = folder.parent / folder.name.removesuffix("_explained")
    assert sorted(p.name for p in agents.glob("seed*/actor.pt")), agents
    assert not list(agents.rglob("checkpoints"))
    return json.loads((explained / "relevance.json").read_text()), agents


def _same_explanation(again: dict, committed: dict) -> None:
    assert [r["run_dir"] for r in again["per_run"]] == [r["run_dir"] for r in committed["per_run"]]
    for key in ("relevance", "heatmap", "entity_importance", "joint_importance"):
        np.testing.assert_allclose(again[key], committed[key], rtol=1e-7, atol=1e-12, err_msg=key)
    assert again["reading"] == committed["reading"]
    assert again["seed_agreement"] == committed["seed_agreement"]
    for run, ours in zip(committed["per_run"], again["per_run"]):  # the explained episodes themselves
        assert (
            ours["episode_lengths"] == run["episode_lengths"] and sum(run["episode_lengths"]) == run["steps"]
        )
        assert ours["episodes_at_time_limit"] == run["episodes_at_time_limit"]
        np.testing.assert_allclose(ours["episode_returns"], run["episode_returns"], rtol=1e-6)


def _explain_here(agents: Path, episodes: int, out: Path, sign: str = "signed") -> str:
    """What ``lrprl-explain runs=[agents] episodes=… log_to_runs=false`` does and prints of the
    readings, in this process (the CLI itself: tests/test_explain.py)."""
    from lrprl.analysis.heatmap_reading import describe, describe_counts
    from lrprl.apps.schemas import explain_dir
    from lrprl.explain.relevance import explain

    report = explain([agents], explain_dir(str(out), [str(agents)]), episodes, sign=sign, log_to_runs=False)
    lines = [f"heatmap: {line}" for line in describe(report["reading"], report["actions"])]
    return "\n".join(lines + [f"seeds: {line}" for line in describe_counts(report["seed_agreement"])])

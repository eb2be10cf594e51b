"""Committed trained agents (``docs/results/<study>/<agents>/seed*/``: result.json + actor.pt):
``lrprl-explain`` over them, without training, gives back their committed explanation
(``<agents>_explained/relevance.json``) — what ``make explain-agents`` does on a fresh clone —
on this CPU's matmul kernels and on MKL's other code paths (``MKL_CBWR``: what another x86-64
CPU runs). Explanations are float64 (lrprl.explain.explain_run): measured, the re-explained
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


# every MKL path for the MLP agents (the ones a float32 rollout was sensitive for), native for all
CASES = [(e, "native") for e in EXPLAINED] + [
    (e, path) for e in EXPLAINED if e.name.startswith("mlp") for path in ("COMPATIBLE", "AVX2")
]


@pytest.mark.parametrize(
    "explained,mkl_path", CASES, ids=lambda v: f"{v.parent.name}/{v.name}" if isinstance(v, Path) else v
)
def test_committed_agents_explain_again_to_their_committed_relevance(
    explained, mkl_path, tmp_path, monkeypatch
):
    committed = json.loads((explained / "relevance.json").read_text())
    agents = explained.parent / explained.name.removesuffix("_explained")
    assert sorted(p.name for p in agents.glob("seed*/actor.pt")), agents  # weights alone, no checkpoints
    assert not list(agents.rglob("checkpoints"))
    episodes = committed["episodes"]
    if mkl_path == "native":  # in this process (on whatever path its MKL took: native unless MKL_CBWR)
        monkeypatch.chdir(ROOT)  # (the run directories as the committed file names them)
        out = _explain_here(agents.relative_to(ROOT), episodes, tmp_path)
    else:  # MKL reads MKL_CBWR when it loads: a fresh lrprl-explain
        cmd = [
            os.path.join(os.path.dirname(sys.executable), "lrprl-explain"),
            f"runs=[{agents.relative_to(ROOT)}]",
            f"episodes={episodes}",
            "log_to_runs=false",
            "training=false",
            f"out={tmp_path}",
        ]
        env = {k: v for k, v in os.environ.items() if k != "MKL_CBWR"} | {"MKL_CBWR": mkl_path}
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=ROOT, env=env)
        assert proc.returncode == 0, proc.stdout + proc.stderr
        out = proc.stdout
    again = json.loads((tmp_path / "relevance.json").read_text())
    assert [r["run_dir"] for r in again["per_run"]] == [r["run_dir"] for r in committed["per_run"]]
    for key in ("relevance", "heatmap", "entity_importance", "joint_importance"):
        np.testing.assert_allclose(again[key], committed[key], rtol=1e-7, atol=1e-12, err_msg=key)
    assert again["reading"] == committed["reading"]
    assert again["seed_agreement"] == committed["seed_agreement"]
    anchor = anchor_of(committed["entities"])  # the goal, or Walker2d's torso
    assert f"seeds: {anchor} the top entity" in out
    assert f"heatmap: {anchor} the top entity" in out


def _explain_here(agents: Path, episodes: int, out: Path) -> str:
    """What ``lrprl-explain runs=[agents] episodes=… log_to_runs=false`` does and prints of the
    readings, in this process (the CLI itself: the forced MKL paths above and tests/test_explain.py)."""
    from lrprl.analysis.heatmap_reading import describe, describe_counts
    from lrprl.apps.schemas import explain_dir
    from lrprl.explain import explain

    report = explain([agents], explain_dir(str(out), [str(agents)]), episodes, log_to_runs=False)
    lines = [f"heatmap: {line}" for line in describe(report["reading"], report["actions"])]
    return "\n".join(lines + [f"seeds: {line}" for line in describe_counts(report["seed_agreement"])])

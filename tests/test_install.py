"""A non-editable install: the wheel ``pip`` builds from this tree holds the package and its
Hydra config tree, and its console scripts run from a directory that is not the repository."""

import json
import os
import subprocess
import sys
from pathlib import Path

from helpers import TINY

ROOT = Path(__file__).resolve().parents[1]


def run(cmd, **kwargs):
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600, **kwargs)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return proc.stdout


def test_the_wheel_installs_and_its_apps_run_from_anywhere(tmp_path):
    wheels, target, work = tmp_path / "wheels", tmp_path / "site", tmp_path / "elsewhere"
    pip = [sys.executable, "-m", "pip", "-q", "--disable-pip-version-check"]
    run([*pip, "wheel", "--no-deps", "--no-build-isolation", str(ROOT), "-w", str(wheels)])
    (wheel,) = wheels.glob("lrprl-*.whl")
    run([*pip, "install", "--no-deps", "--no-compile", "--target", str(target), str(wheel)])
    assert (target / "lrprl" / "conf" / "train.yaml").is_file()
    work.mkdir()
    env = os.environ | {"PYTHONPATH": os.pathsep.join([str(target), os.environ.get("PYTHONPATH", "")])}
    where = run([sys.executable, "-c", "import lrprl; print(lrprl.__file__)"], cwd=work, env=env)
    assert where.startswith(str(target)), where  # the installed copy, not this tree
    bin_ = target / "bin"
    out = run([str(bin_ / "lrprl-train"), *TINY, "net=mlp", "hydra.run.dir=run"], cwd=work, env=env)
    assert out.startswith("done:") or "\ndone:" in out, out
    result = json.loads((work / "run" / "result.json").read_text())
    assert result["status"] == "done" and result["frames"] == result["config"]["budget"]["total_frames"]
    run([str(bin_ / "lrprl-explain"), "runs=[run]", "episodes=1", "out=explained"], cwd=work, env=env)
    explained = json.loads((work / "explained" / "relevance.json").read_text())
    assert explained["entities"] == result["entities"] and explained["actions"] == result["actions"]
    heat = explained["heatmap"]  # rows scaled to their maximum: one 1 per action
    assert len(heat) == len(result["actions"]) and all(max(row) == 1.0 for row in heat)
    faith = ["runs=[run]", "episodes=2", "methods=[lrp_epsilon,saliency]", "references=[zero]", "random_orders=1",
             "max_states=10", "pool=2", "out=faith"]  # fmt: skip
    run([str(bin_ / "lrprl-faithfulness"), *faith], cwd=work, env=env)  # captum, its conf, from the wheel
    md = (work / "faith" / "faithfulness.md").read_text()
    assert "lrp_epsilon" in md and "saliency" in md and "ρ" in md, md[:2000]
    shown = run([str(bin_ / "lrprl-inspect"), "run/run.mcap"], cwd=work, env=env)
    assert "/eval" in shown and "/train" in shown, shown

"""The house's layers: which package may import which (no upward arrow, no circle), every module
importable first thing in a fresh interpreter, and the entity graphs' order independent of the
interpreter's hash seed."""

import ast
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.fast

ROOT = Path(__file__).resolve().parents[1] / "lrprl"
# each package and the packages it may import: a layer imports only those below it
LAYERS = {
    "envs": set(),  # robots, entities, the ablation setting, env options, transforms, factory
    "nets": {"envs"},
    "lrp": {"envs", "nets"},
    "runs": {"envs"},  # config, run directory, checkpoints, logs, launches
    "analysis": {"envs", "runs"},  # statistics, reports, figures: no torch
    "sac": {"envs", "nets", "runs"},  # training (LRP during training is a callback: no lrp, no explain)
    "explain": {"envs", "nets", "lrp", "runs", "sac", "analysis"},
    "apps": {"envs", "nets", "lrp", "runs", "analysis", "sac", "explain"},
}


def modules():
    for path in sorted(ROOT.rglob("*.py")):
        parts = path.relative_to(ROOT.parent).with_suffix("").parts
        yield ".".join(parts[:-1] if parts[-1] == "__init__" else parts), path


def imported(path: Path):
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            yield node.module
        elif isinstance(node, ast.Import):
            yield from (a.name for a in node.names)


def test_lrprl_holds_its_layers_and_nothing_else_at_the_top():
    top = sorted(p.name for p in ROOT.iterdir() if p.name != "__pycache__")
    assert top == sorted(["__init__.py", "conf", *LAYERS]), top


def test_no_package_imports_a_layer_above_it():
    upward = []
    for name, path in modules():
        parts = name.split(".")
        if len(parts) < 2:
            continue
        for target in imported(path):
            t = target.split(".")
            if t[0] == "lrprl" and len(t) > 1 and t[1] != parts[1] and t[1] not in LAYERS[parts[1]]:
                upward.append(f"{name} imports {target}")
    assert not upward, "\n".join(upward)


def test_the_analysis_and_run_layers_load_no_torch_and_no_mujoco():
    code = (
        "import sys, lrprl.analysis.report, lrprl.analysis.faithfulness_report, lrprl.analysis.stats, "
        "lrprl.envs.setting, lrprl.runs.run, lrprl.runs.config, lrprl.runs.mcap_log; "
        "print(sorted(m for m in ('torch', 'mujoco', 'gymnasium') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and out.stdout.strip() == "[]", out.stdout + out.stderr[-2000:]


FORK_EACH = """
import importlib, os, sys
for lib in ("torch", "torchrl", "torchrl.envs", "torchrl.collectors", "torchrl.objectives", "torchrl.data",
            "tensordict", "tensordict.nn", "mujoco", "gymnasium", "gymnasium_robotics", "hydra", "omegaconf",
            "scipy.stats", "statsmodels.api", "matplotlib.pyplot", "captum.attr", "mcap", "imageio.v3", "tqdm"):
    importlib.import_module(lib)  # the libraries once; no lrprl module is loaded in this parent
assert not any(m == "lrprl" or m.startswith("lrprl.") for m in sys.modules)
failed = []
for name in sys.argv[1:]:
    pid = os.fork()
    if pid == 0:  # a child per module: lrprl's modules load fresh, the module first
        try:
            importlib.import_module(name)
        except BaseException as e:
            print(f"{name}: {type(e).__name__}: {e}", flush=True)
            os._exit(1)
        os._exit(0)
    if os.waitpid(pid, 0)[1]:
        failed.append(name)
print("FAILED", *failed)
"""


def test_every_module_imports_first_thing_on_its_own():
    """No import circle: each of lrprl's modules is importable before any other of them (the
    libraries are loaded once in a parent; each module in a forked child with no lrprl module)."""
    names = [name for name, _ in modules()]
    assert len(names) > 60
    out = subprocess.run(
        [sys.executable, "-c", FORK_EACH, *names], capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0 and out.stdout.strip().endswith("FAILED"), (
        out.stdout[-3000:] + out.stderr[-2000:]
    )


GRAPHS = """
import json, sys
from lrprl.envs import ROBOTS, entity_graph
out = {}
for name in [*ROBOTS, "lrprl_test_robots:Crawler-v0"]:
    g = entity_graph(name)
    out[name] = [g.entities, g.nodes, g.senders, g.receivers, g.edge_entities, g.action_names,
                 {k: list(v) for k, v in g.obs_indices.items()}, g.edge_index.tolist()]
print(json.dumps(out))
"""


def test_the_entity_graphs_do_not_depend_on_the_hash_seed():
    """Set and dict orders of strings change with ``PYTHONHASHSEED``; the graphs (and so every
    saved network's input order) must not — three fresh interpreters, three seeds."""
    robots = str(Path(__file__).parent / "robots")
    env = os.environ | {"PYTHONPATH": os.pathsep.join([robots, os.environ.get("PYTHONPATH", "")])}
    seen = []
    for seed in ("0", "1", "4242"):
        out = subprocess.run(
            [sys.executable, "-c", GRAPHS],
            capture_output=True,
            text=True,
            timeout=300,
            env=env | {"PYTHONHASHSEED": seed},
        )
        assert out.returncode == 0, out.stderr[-2000:]
        seen.append(json.loads(out.stdout))
    assert seen[0] == seen[1] == seen[2]
    assert len(seen[0]) >= 6 and all(len(g[0]) > 1 for g in seen[0].values())


def test_modules_and_functions_stay_small():
    """A module does one job (≤ 300 lines), a function one step (≤ 50 lines)."""
    big = []
    for name, path in modules():
        source = path.read_text()
        if source.count("\n") > 300:
            big.append(f"{name}: {source.count(chr(10))} lines")
        for node in ast.walk(ast.parse(source)):
            if (
                isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
                and node.end_lineno - node.lineno >= 50
            ):
                big.append(f"{name}.{node.name}: {node.end_lineno - node.lineno + 1} lines")
    assert not big, "\n".join(big)

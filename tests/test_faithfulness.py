"""Test-time faithfulness (lrprl.explain.faithfulness) on the committed trained FetchReachJoint agents:
paired episodes are the lone env's episodes, an entity the policy cannot read changes nothing,
deletion curves and AOPC, the figure, and the command line with the report's section."""

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from helpers import run_app, sequential_rollouts
from torch import nn

from lrprl.analysis.faithfulness_report import faithfulness_figure, summarise
from lrprl.envs import EnvOptions, make_env
from lrprl.explain.faithfulness import agent_faithfulness, write
from lrprl.explain.perturbation import PairedEpisodes, aopc
from lrprl.explain.relevance import load_policy

ROOT = Path(__file__).resolve().parents[1]
AGENTS = {net: ROOT / f"docs/results/fetch_reach_recipe/{net}/seed0" for net in ("gn", "mlp")}
COMMITTED = sorted(p.parent for p in ROOT.glob("docs/results/*/*_faithfulness/faithfulness.json"))
SMALL = dict(episodes=2, methods=("lrp_epsilon", "saliency"), random_orders=2, max_states=40, pool=8)


def agent(net):
    actor, config, _ = load_policy(AGENTS[net])
    return actor.double(), config


@pytest.mark.parametrize("net", ["gn", "mlp"])
def test_paired_rows_run_the_episode_a_lone_env_runs_from_that_seed(net):
    actor, config = agent(net)
    lone = make_env(EnvOptions.of_config(config))
    lone.base_env._env.reset(seed=7)
    expected = sequential_rollouts(lone, actor, 1)
    for pool in (4, 2):  # one batch with an idle row; two batches
        episodes = PairedEpisodes(actor, config, pool=pool)
        d = episodes.graph.obs_dim
        returns, _, states = episodes.run(
            torch.zeros(1, d, dtype=torch.bool), torch.zeros(1, d), [7, 7, 8], True
        )
        episodes.close()
        assert returns[0, 0] == returns[0, 1] != returns[0, 2]
        assert returns[0, 0] == pytest.approx(float(expected["next", "episode_reward"][-1]), abs=1e-6)
        assert torch.equal(states[0], expected["observation"].double())
        assert torch.equal(states[0], states[1]) and not torch.equal(states[0], states[2])


def test_an_entity_the_policy_cannot_read_changes_nothing_and_a_read_one_does():
    """The goal's first-layer weights zeroed: replacing the goal leaves every paired episode and
    action exactly as they were (drop 0, |Δa| 0, LRP importance 0); replacing elbow_flex does not."""
    actor, config = agent("mlp")
    first = next(m for m in actor.modules() if isinstance(m, nn.Linear))
    result = agent_faithfulness(actor, config, references=("mean",), **SMALL)
    with torch.no_grad():
        first.weight[:, -3:] = 0  # the goal's 3 dims, last in FetchReachJoint's observation
    blind = agent_faithfulness(actor, config, references=("mean",), **SMALL)
    assert result["entities"][-1] == "goal"
    for r, goal_drop in ((result, "nonzero"), (blind, 0.0)):
        mean = r["references"]["mean"]
        single = mean["single"]
        assert single["elbow_flex"]["drop"] != 0
        assert mean["action_change"]["norm"][result["entities"].index("elbow_flex")] > 1e-3
        if goal_drop == 0.0:
            assert single["goal"]["drop"] == 0 and mean["action_change"]["norm"][-1] == 0
            assert mean["importance"]["lrp_epsilon"]["signed"][-1] == 0
        else:
            assert mean["action_change"]["norm"][-1] > 1e-3


def test_deletion_curves_start_unperturbed_and_end_all_replaced():
    actor, config = agent("gn")
    r = agent_faithfulness(actor, config, references=("zero",), **SMALL)
    deletion = r["references"]["zero"]["deletion"]
    curves = [*deletion["curves"].values(), *deletion["random_curves"]]
    assert len(deletion["random_curves"]) == 2 and all(len(c) == len(r["entities"]) + 1 for c in curves)
    assert all(c[0] == pytest.approx(r["return"]) for c in curves)
    assert len({c[-1] for c in curves}) == 1  # every entity replaced: one condition
    actions = [*deletion["action_curves"].values()]
    assert all(c[0] == 0 for c in actions) and len({c[-1] for c in actions}) == 1
    assert all(c[-1] > 0 for c in actions)
    for key, curve in deletion["curves"].items():
        assert deletion["aopc"][key] == pytest.approx(np.mean(curve[0] - np.asarray(curve)))
        imp = r["references"]["zero"]["importance"][key.split("/")[0]][key.split("/")[1]]
        assert [r["entities"].index(e) for e in deletion["orders"][key]] == list(
            np.argsort(-np.asarray(imp), kind="stable")
        )


def test_aopc_is_the_mean_drop_along_the_curve():
    assert aopc([0.0, -1.0, -3.0, -4.0]) == pytest.approx((0 + 1 + 3 + 4) / 4)
    assert aopc([2.0, 2.0]) == 0


def test_the_figure_shows_the_summary(tmp_path):
    actor, config = agent("mlp")
    runs = [agent_faithfulness(actor, config, references=("mean",), seed=s, **SMALL) for s in (0, 1)]
    s = summarise(runs)["references"]["mean"]
    fig = faithfulness_figure(
        s, runs[0]["entities"], "FetchReachJoint MLP (mean reference)", tmp_path / "f.png"
    )
    bars_ax, curves_ax = fig.axes[:2]
    heights = [p.get_height() for p in bars_ax.patches]
    assert heights == pytest.approx([s["single"][e]["mean"] for e in runs[0]["entities"]])
    lines = {line.get_label(): list(line.get_ydata()) for line in curves_ax.lines}
    assert lines["lrp_epsilon/signed"] == pytest.approx(s["methods"]["lrp_epsilon/signed"]["curve"])
    assert lines["random orders (mean)"] == pytest.approx(s["random_curve"])
    assert "mean reference" in fig._suptitle.get_text()


@pytest.mark.slow
def test_the_command_line_and_the_reports_section(tmp_path):
    out = tmp_path / "faith"
    args = [f"runs=[{AGENTS['gn']}]", "episodes=2", "methods=[lrp_epsilon,lrp_reference]",
           "references=[mean]", "random_orders=2", "max_states=40", "pool=8", f"out={out}"]  # fmt: skip
    proc = run_app("lrprl-faithfulness", *args, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "1 agent(s) of fetch_reach (gn)" in proc.stdout
    summary = json.loads((out / "faithfulness.json").read_text())
    assert set(summary["references"]) == {"mean"} and len(summary["per_run"]) == 1
    methods = summary["references"]["mean"]["methods"]
    assert set(methods) == {
        f"{m}/{s}" for m in ("lrp_epsilon", "lrp_reference") for s in ("signed", "magnitude")
    }
    assert all(0 <= m["gap"]["gap"] <= 1 and -1 <= m["rank"]["spearman"] <= 1 for m in methods.values())
    md = (out / "faithfulness.md").read_text()
    assert "| goal |" in md and "| lrp_reference/magnitude |" in md
    assert (out / "faithfulness_mean.png").is_file() and (out / "sensitivity_mean.png").is_file()
    sweeps = ROOT / "docs/results/fetch_reach_recipe/runs"
    relevance = ROOT / "docs/results/fetch_reach_recipe/gn_explained/relevance.json"
    report = [
        f"sweeps=[{sweeps}]",
        f"relevance={relevance}",
        f"faithfulness=[{out / 'faithfulness.json'}]",
    ]
    proc = run_app("lrprl-report", *report, f"out={tmp_path / 'report'}", timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    text = (tmp_path / "report" / "report.md").read_text()
    assert "## Test-time faithfulness: what the trained agents use (fetch_reach, GN agents)" in text
    assert "Retraining faithfulness per entity (occlusion) — *what the task needs*" in text
    assert (tmp_path / "report" / "faithfulness_fetch_reach_gn_mean.png").is_file()
    (tmp_path / "bad.json").write_text('{"env": "fetch_reach"')
    proc = run_app(
        "lrprl-report", *report[:2], f"faithfulness=[{tmp_path / 'bad.json'}]", f"out={tmp_path / 'refused'}"
    )
    assert proc.returncode == 1 and proc.stderr.strip().count("\n") == 0
    assert "not an lrprl-faithfulness faithfulness.json" in proc.stderr
    assert not (tmp_path / "refused").exists()


@pytest.mark.parametrize("committed", COMMITTED, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_a_committed_faithfulness_is_what_its_measurements_give(committed, tmp_path, monkeypatch):
    """The committed tables, figures' inputs and statistics are regenerated from the committed
    per-agent measurements (the report reads them; measuring again takes ~40 min); they measured
    the committed agents of the study, every one of them."""
    saved = json.loads((committed / "faithfulness.json").read_text())
    monkeypatch.chdir(ROOT)
    write(tmp_path, saved["per_run"], saved["skipped"], saved["settings"])
    assert (tmp_path / "faithfulness.md").read_text() == (committed / "faithfulness.md").read_text()
    _close(json.loads((tmp_path / "faithfulness.json").read_text()), saved)  # every statistic, to 1e-9
    agents = committed.parent / committed.name.removesuffix("_faithfulness")
    assert sorted(r["run_dir"] for r in saved["per_run"]) == sorted(
        str(p.parent.relative_to(ROOT)) for p in agents.glob("seed*/actor.pt")
    )
    assert saved["settings"]["episodes"] >= 20 and set(saved["settings"]["references"]) == {"zero", "mean"}


def _close(a, b, where="$"):
    """``a == b`` but for floats, equal to 1e-9 (relative; NaN equal to NaN): another CPU's numpy
    may sum in another order."""
    if isinstance(a, dict):
        assert a.keys() == b.keys(), where
        for k in a:
            _close(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, list):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            _close(x, y, f"{where}[{i}]")
    elif isinstance(a, float) or isinstance(b, float):
        assert (np.isnan(a) and np.isnan(b)) or a == pytest.approx(b, rel=1e-9, abs=1e-12), where
    else:
        assert a == b, where


def test_runs_with_critics_are_scored_by_the_critic_methods_too(tmp_path):
    """A run that kept its critics (critic.pt) gets the critic-based predictors beside the
    attribution methods, scored alike; a run without them (the committed agents) does not."""
    from helpers import config, train_run

    from lrprl.explain.faithfulness import faithfulness

    run = tmp_path / "fetch_reach/mlp/standard/seed0"
    train_run(config("env=fetch_reach", "net=mlp", "budget.total_frames=600"), run)
    assert (run / "critic.pt").is_file()
    small = {k: v for k, v in SMALL.items() if k != "methods"}
    summary = faithfulness([run], tmp_path / "f", methods=("lrp_epsilon",), references=("zero",), **small)
    methods = summary["references"]["zero"]["methods"]
    for m in ("critic_advantage", "lrp_value", "integrated_gradients_value", "lrp_epsilon"):
        assert {f"{m}/signed", f"{m}/magnitude"} <= set(methods), m
    assert all(
        -1 <= m["rank"]["spearman"] <= 1
        for m in methods.values()
        if m["rank"]["spearman"] == m["rank"]["spearman"]
    )
    without = faithfulness(
        [AGENTS["mlp"]], tmp_path / "g", methods=("lrp_epsilon",), references=("zero",), **small
    )
    assert not any(k.startswith("critic") for k in without["references"]["zero"]["methods"])

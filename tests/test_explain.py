"""lrprl-explain on real trained runs: files, aggregation over seeds, MCAP logging, training curves."""

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from helpers import assert_png_shows, config, run_app

from lrprl.analysis.figures import heatmap_figure, importance_figure, importance_over_training_figure
from lrprl.explain.relevance import during_training, load_critics, load_policy
from lrprl.explain.relevance_files import figure_title
from lrprl.runs import checkpoint
from lrprl.runs.finding import find_runs
from lrprl.runs.mcap_log import read_log
from lrprl.sac import train


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    root = tmp_path_factory.mktemp("sweep")
    cfg = config("env=fetch_reach", "net=gn", "explain_during_training=true")  # seeds 0 and 1 as one ensemble
    train(cfg, {seed: root / f"seed{seed}" for seed in (0, 1)}, on_eval_of=during_training)
    (root / "broken").mkdir()
    (root / "broken" / "result.json").write_text(json.dumps({"status": "failed"}))
    return root


def test_a_done_run_keeps_its_critics_beside_its_actor(sweep, tmp_path):
    """``critic.pt`` holds the twin critics the run trained, member by member of the pack (each
    its own: the two members' differ); loaded weights-only, they are the checkpoint's, and a run
    without ``critic.pt`` loads them from its checkpoint; one with neither says so in one line."""
    import shutil

    state = checkpoint.load_state(checkpoint.latest(sweep / "seed0" / "checkpoints"))
    q1, q2, cfg = load_critics(sweep / "seed0")
    for i, q in enumerate((q1, q2)):
        for key, value in q.module.state_dict().items():
            assert torch.equal(value, state["sac"]["qvalue_network_params." + key][i]), key
    other, _, _ = load_critics(sweep / "seed1")
    assert not torch.equal(other.module.mlp[0].weight, q1.module.mlp[0].weight)
    td = load_policy(sweep / "seed0")[0](_fetch_states())
    assert q1(td.clone())["state_action_value"].shape == (5, 1)
    copy = tmp_path / "seed0"
    shutil.copytree(sweep / "seed0", copy)
    (copy / "critic.pt").unlink()
    again, _, _ = load_critics(copy)
    assert all(
        torch.equal(a, b) for a, b in zip(again.module.state_dict().values(), q1.module.state_dict().values())
    )
    shutil.rmtree(copy / "checkpoints")
    with pytest.raises(checkpoint.CheckpointError, match="no critic.pt and no checkpoint"):
        load_critics(copy)


def _fetch_states():
    from lrprl.envs import make_env

    return make_env("fetch_reach", obs="graph", seed=0).rollout(5)


def test_loaded_policy_has_the_checkpointed_weights(sweep):
    actor, cfg, frames = load_policy(sweep / "seed0")
    assert frames == 400 and cfg["seed"] == 0
    state = checkpoint.load_state(checkpoint.latest(sweep / "seed0" / "checkpoints"))
    trained = {k: v for k, v in state["sac"].items() if k.startswith("actor_network_params.")}
    assert trained  # the member's slice of the stacked state it trained with
    net = dict(actor.module[0].module.state_dict())
    for key, value in trained.items():
        assert torch.equal(net[key.removeprefix("actor_network_params.")], value), key


def test_explain_app_over_a_sweep(sweep, tmp_path):
    out = tmp_path / "explained"
    proc = run_app("lrprl-explain", f"runs=[{sweep}]", "episodes=2", f"out={out}")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    report = json.loads((out / "relevance.json").read_text())
    assert report["entities"][-1] == "goal" and len(report["actions"]) == 7
    assert report["seed_norm"] == "none"  # the paper's pooling unless asked (seed_norm=max)
    assert len(report["per_run"]) == 2 and report["per_run"][0]["steps"] == 100  # 2 episodes × 50
    assert [s["run_dir"].endswith("broken") for s in report["skipped"]] == [True]
    per_run = np.array([r["relevance"] for r in report["per_run"]])
    np.testing.assert_allclose(report["relevance"], per_run.mean(0), rtol=1e-6)
    heat = np.array(report["heatmap"])
    np.testing.assert_allclose(heat.max(1), 1.0)
    assert max(report["entity_importance"]) == 1.0 and max(report["joint_importance"]) == 1.0
    npz = np.load(out / "relevance.npz")
    np.testing.assert_allclose(npz["per_run"], per_run, rtol=1e-6)
    actions, entities, title = report["actions"], report["entities"], figure_title(report)
    assert_png_shows(
        out / "heatmap.png", lambda p: heatmap_figure(heat, actions, entities, p, title), "the heatmap"
    )
    spread = [
        np.std([r[k] for r in report["per_run"]], axis=0, ddof=1)
        for k in ("entity_importance", "joint_importance")
    ]
    assert_png_shows(
        out / "importance.png",
        lambda p: importance_figure(
            entities, report["entity_importance"], actions, report["joint_importance"], p, *spread
        ),
        "the importances",
    )
    logs = [read_log(Path(r) / "run.mcap") for r in find_runs([sweep]) if (Path(r) / "run.mcap").is_file()]
    training = [m for log in logs for m in log.topic("/relevance") if m["source"] == "training"]
    frames = sorted({m["frame"] for m in training})
    over = np.array(
        [np.mean([m["entity_importance"] for m in training if m["frame"] == f], 0) for f in frames]
    )
    assert_png_shows(
        out / "importance_over_training.png",
        lambda p: importance_over_training_figure(frames, over, entities, p),
        "importance over training",
    )
    log = read_log(sweep / "seed0" / "run.mcap")
    assert log.complete
    sources = [m["source"] for m in log.topic("/relevance")]
    assert sources.count("training") == 2 and sources[-1] == "lrprl-explain"  # one per evaluation, then ours
    training = [m for m in log.topic("/relevance") if m["source"] == "training"]
    assert [m["frame"] for m in training] == [200, 400]
    assert len(training[0]["relevance"]) == 7 * 8


def test_a_run_shipped_as_result_and_actor_alone_explains_as_the_trained_run(sweep, tmp_path):
    import shutil

    shipped = tmp_path / "shipped" / "seed0"  # what a committed study keeps of a run
    shipped.mkdir(parents=True)
    for name in ("result.json", "actor.pt"):
        shutil.copy(sweep / "seed0" / name, shipped / name)
    assert (shipped / "actor.pt").stat().st_size < 100_000
    actor, cfg, frames = load_policy(shipped)
    trained, *_ = load_policy(sweep / "seed0")
    assert frames == 400 and cfg["seed"] == 0
    for (k, a), (_, b) in zip(actor.state_dict().items(), trained.state_dict().items(), strict=True):
        assert torch.equal(a, b), k
    out = tmp_path / "explained"
    args = [f"runs=[{shipped.parent}]", "episodes=1", "log_to_runs=false", "training=false", f"out={out}"]
    proc = run_app("lrprl-explain", *args)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert json.loads((out / "relevance.json").read_text())["per_run"][0]["steps"] == 50
    (shipped / "actor.pt").write_bytes(b"not a policy")
    with pytest.raises(checkpoint.CheckpointError, match="actor.pt is unreadable"):
        load_policy(shipped)


def test_explain_rejects_a_path_that_is_not_there(tmp_path):
    with pytest.raises(FileNotFoundError):
        find_runs([tmp_path / "nope"])
    proc = run_app("lrprl-explain", "runs=[]")
    assert proc.returncode != 0 and "needs runs" in proc.stdout + proc.stderr


def test_an_out_dir_that_cannot_be_written_stops_explain_before_any_run_log_is_touched(sweep, tmp_path):
    (tmp_path / "afile").write_text("a file, not a directory")
    before = {p: p.stat().st_mtime_ns for p in sweep.rglob("run.mcap")}
    proc = run_app("lrprl-explain", f"runs=[{sweep}]", "episodes=1", f"out={tmp_path}/afile/explained")
    assert proc.returncode == 1 and "afile is a file, not a directory" in proc.stderr.strip().splitlines()[-1]
    assert {p: p.stat().st_mtime_ns for p in sweep.rglob("run.mcap")} == before


@pytest.mark.fast
def test_seed_norm_max_weighs_every_seed_the_same():
    """Two seeds reading different entities, one 10x larger in scale: the raw mean (the paper's
    pooling) is the large seed's reading; scaled to max |R| = 1 first, both weigh the same."""
    from lrprl.explain.relevance import pooled

    small, large = torch.tensor([[1.0, 0.0], [0.0, 0.5]]), torch.tensor([[0.0, 10.0], [0.0, 10.0]])
    torch.testing.assert_close(pooled([small, large]), (small + large) / 2)
    torch.testing.assert_close(pooled([small, large], "max"), torch.tensor([[0.5, 0.5], [0.0, 0.75]]))
    torch.testing.assert_close(pooled([small, torch.zeros(2, 2)], "max"), small / 2)  # a silent seed
    with pytest.raises(ValueError, match="valid: none, max"):
        pooled([small], "sum")


@pytest.mark.fast
@pytest.mark.parametrize("study", ["walker2d_recipe/mlp256_explained", "fetch_reach_recipe/gn_explained"])
def test_a_committed_explanation_repooled_as_it_was_is_itself(study):
    """repool(report, "none") of a committed relevance.json gives back its own pooled matrix,
    heatmap and reading: the per-run matrices it holds are all a repooling needs."""
    from lrprl.explain.relevance import repool

    report = json.loads((Path(__file__).parents[1] / "docs/results" / study / "relevance.json").read_text())
    again = repool(report, "none")
    np.testing.assert_allclose(again["relevance"], report["relevance"], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(again["heatmap"], report["heatmap"], rtol=1e-12, atol=1e-15)
    assert again["reading"] == report["reading"] and again["seed_agreement"] == report["seed_agreement"]


REPOOLED = ["walker2d_recipe/mlp256_explained", "walker2d_recipe/gn64_explained", "fetch_reach_recipe/gn_explained",
            "fetch_reach_recipe/mlp_explained", "fetch_reach_recipe/adaptation_sources_explained"]  # fmt: skip


@pytest.mark.fast
@pytest.mark.parametrize("study", REPOOLED)
def test_the_committed_seed_norm_max_files_are_the_repooled_explanations(study):
    """``relevance_seed_norm_max.json`` beside each committed explanation is what
    ``repool(…, "max")`` makes of it now; the Walker2d README's reading: the torso first."""
    from lrprl.explain.relevance import repool

    folder = Path(__file__).parents[1] / "docs/results" / study
    committed = json.loads((folder / "relevance_seed_norm_max.json").read_text())
    again = repool(json.loads((folder / "relevance.json").read_text()), "max")
    np.testing.assert_allclose(committed["relevance"], again["relevance"], rtol=1e-12, atol=1e-15)
    assert committed["reading"] == again["reading"] and committed["seed_norm"] == "max"
    if study == "walker2d_recipe/mlp256_explained":
        importance = dict(zip(committed["entities"], committed["entity_importance"]))
        assert max(importance, key=importance.get) == "torso"
        assert committed["reading"]["torso_top"] == ["leg", "thigh_left", "leg_left"]


@pytest.mark.fast
def test_the_walker2d_readmes_explanation_episodes_are_the_committed_ones():
    """The Walker2d study's table of its explanation episodes (mean return, episodes at the
    1000-step limit, steps explained) and its count of episodes at the limit, read from the
    committed relevance.json."""
    folder = Path(__file__).parents[1] / "docs/results/walker2d_recipe"
    readme = (folder / "README.md").read_text()
    runs = json.loads((folder / "mlp256_explained/relevance.json").read_text())["per_run"]
    for run in runs:
        mean = f"{round(np.mean(run['episode_returns'])):,}".replace(",", " ")
        steps = f"{run['steps']:,}".replace(",", " ")
        row = f"| {run['seed']} | "
        line = next(line for line in readme.splitlines() if line.startswith(row) and "/20" in line)
        assert f"| {mean} | {run['episodes_at_time_limit']}/20" in line and f"| {steps} |" in line, line
    limit, total = (
        sum(r["episodes_at_time_limit"] for r in runs),
        sum(len(r["episode_returns"]) for r in runs),
    )
    assert f"{limit} of the {total} explanation episodes reach the limit" in readme
    overall = f"{round(np.mean([g for r in runs for g in r['episode_returns']])):,}".replace(",", " ")
    assert f"(explanation episodes: {overall})" in readme

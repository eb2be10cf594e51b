"""Fault adaptation: continue a trained run under a broken joint, and the adaptation report."""

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from helpers import TINY, assert_png_shows, config, run_app, train_run
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

from lrprl.analysis import adaptation, adaptation_report
from lrprl.explain.relevance import during_training
from lrprl.runs import checkpoint, run
from lrprl.runs.mcap_log import read_log
from lrprl.sac import train
from lrprl.sac.member import _adapt_from


@pytest.fixture(scope="module")
def sources(tmp_path_factory):
    """Two finished standard MLP runs laid out as a sweep (<env>/<net>/standard/seed<k>)."""
    root = tmp_path_factory.mktemp("sources")
    for seed in (0, 1):
        cfg = config("env=fetch_reach", "net=mlp", f"seed={seed}", "explain_during_training=true")
        train_run(
            cfg, root / f"fetch_reach/mlp/standard/seed{seed}", on_eval=during_training(run.plain_config(cfg))
        )
    return root


def test_an_adapting_run_starts_from_the_source_and_records_it(sources, tmp_path):
    source = sources / "fetch_reach/mlp/standard/seed0"
    cfg = config("env=fetch_reach", "net=mlp", "setting=block:elbow_flex", f"init_from={sources}")
    saved = checkpoint.load_state(checkpoint.latest(source / "checkpoints"))
    buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(1000), batch_size=8)
    start = _adapt_from(source, buffer, "empty")  # networks and temperature, not the optimiser
    assert start.keys() == {"sac"} and start["sac"].keys() == saved["sac"].keys()
    assert all(torch.equal(v, saved["sac"][k]) for k, v in start["sac"].items()) and len(buffer) == 0
    _adapt_from(source, buffer, "keep")
    assert len(buffer) == 400

    seen = {}

    def at_the_fault(frames, states, actor, graph, writer):  # runs right after the frame-0 evaluation
        if frames == 0:
            seen.update({k: v.clone() for k, v in actor.state_dict().items()})

    result = train_run(cfg, tmp_path / "adapted", on_eval=[at_the_fault])
    assert seen.keys() == saved["actor"].keys()
    for key, value in seen.items():  # the broken robot was evaluated with the old policy, unchanged
        assert torch.equal(value, saved["actor"][key]), key
    src = run.read_result(source)
    assert (
        result["init_from"]["run_dir"] == str(source)
        and result["init_from"]["config_hash"] == src["config_hash"]
    )
    assert result["init_from"]["final_performance"] == src["final_performance"]
    assert len(result["init_from"]["joint_importance"]) == 7  # the healthy policy's, from its last evaluation
    assert [e["frame"] for e in result["eval_curve"]] == [0, 200, 400]  # frame 0: the old policy, broken
    meta = read_log(tmp_path / "adapted" / "run.mcap").metadata["init_from"]
    assert json.loads(meta["json"])["run_dir"] == str(source)


@pytest.mark.parametrize(
    "overrides, message",
    [
        (["init_from={tmp}/nowhere"], "no trained run there"),
        (["net=gn", "init_from={src}/fetch_reach/mlp/standard/seed0"], "its net differs"),
        (
            ["env=walker2d", "setting=block:foot", "init_from={src}/fetch_reach/mlp/standard/seed0"],
            "its env differs",
        ),
        (["env.gravity_compensation=true", "init_from={src}"], "env.gravity_compensation"),
        (["init_from={tmp}/occluded"], "observes without occlude:goal"),
        (["init_buffer=some", "init_from={src}"], "init_buffer must be empty or keep"),
    ],
)
def test_a_missing_or_incompatible_source_is_refused_before_anything_is_written(
    sources, tmp_path, overrides, message
):
    occluded = tmp_path / "occluded"
    occluded.mkdir()
    result = run.read_result(sources / "fetch_reach/mlp/standard/seed0")
    result["config"]["setting"] = "occlude:goal"
    run.write_result(occluded, result)
    args = [o.format(tmp=tmp_path, src=sources) for o in overrides]
    base = [] if any(a.startswith("env=") for a in args) else ["env=fetch_reach"]
    net = [] if any(a.startswith("net=") for a in args) else ["net=mlp"]
    setting = [] if any(a.startswith("setting=") for a in args) else ["setting=block:elbow_flex"]
    with pytest.raises(ValueError, match=message):
        train_run(config(*base, *net, *setting, *args), tmp_path / "run")
    assert not (tmp_path / "run").exists()


def test_an_adaptation_sweep_and_its_report(sources, tmp_path):
    sweep = tmp_path / "sweep"  # 2 jobs, adapted and from scratch, each a pack of 3 faults x 2 seeds
    args = [
        "-m", "+experiment=demo_adaptation", *TINY, "net=mlp",
        "env.gravity_compensation=false", "budget.total_frames=400", "seed=0", "ensemble.size=2",
        "ensemble.settings=[block:elbow_flex,block:shoulder_pan,block:wrist_flex]", "setting=${ensemble.settings.0}",
        f"init_from={sources},null", f"hydra.sweep.dir={sweep}",
    ]  # fmt: skip
    proc = run_app("lrprl-train", *args, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert len(list((sweep / "adapted").rglob("result.json"))) == 6
    assert len(list((sweep / "scratch").rglob("result.json"))) == 6
    out = tmp_path / "report"
    rep = run_app("lrprl-report", f"sweeps=[{sweep}]", f"out={out}")
    assert rep.returncode == 0, rep.stderr[-3000:]
    md = (out / "report.md").read_text()
    assert "## Fault adaptation: fetch_reach, MLP agents" in md and "How to read this" in md
    summary = json.loads((out / "report.json").read_text())["fetch_reach_mlp_adaptation"]
    a_run = json.loads(next((sweep / "adapted").rglob("result.json")).read_text())
    title = "fetch_reach (MLP agents): fault adaptation"

    def draw(name):  # both figures are drawn at once: each check compares one of them
        def into(p):
            d = Path(p).parent
            adaptation_report.figures(
                summary, a_run["entities"], a_run["actions"], d, "fetch_reach_mlp", title
            )
            Path(p).write_bytes((d / name).read_bytes())

        return into

    for name in ("adaptation_fetch_reach_mlp.png", "adaptation_importance_fetch_reach_mlp.png"):
        assert_png_shows(out / name, draw(name), name)
    assert list(summary["joints"]) == ["shoulder_pan", "elbow_flex", "wrist_flex"]  # the robot's order
    elbow = summary["joints"]["elbow_flex"]
    assert elbow["seeds"] == [0, 1] and elbow["scratch"]["n"] == 2 and elbow["entity_importance"]["n"] == 2
    assert summary["faithfulness"]["n"] == 3 and summary["faithfulness"]["source"] == "2 source runs"


def test_recovery_substitution_and_fault_faithfulness_on_fixed_numbers():
    def row(seed, joint, adapted, fault, final, importance_before, importance_after, healthy=-5.0):
        evals = [
            {
                "frame": 0,
                "return": fault,
                "entity_importance": importance_before,
                "joint_importance": [0.5, 0.5],
            },
            {
                "frame": 100,
                "return": final,
                "entity_importance": importance_after,
                "joint_importance": [0.5, 0.5],
            },
        ]
        init = (
            {"run_dir": f"s{seed}", "final_performance": healthy, "joint_importance": [1.0, 0.2, 0.6]}
            if adapted
            else None
        )
        return {"seed": seed, "kind": "block", "target": joint, "status": "done", "final_performance": final,
                "evals": evals, "init_from": init, "actions": ["a", "b", "c"]}  # fmt: skip

    rows = []
    for seed in range(3):
        rows.append(row(seed, "a", True, -15.0, -7.0 + 0.1 * seed, [0.1, 0.9], [0.6, 0.4 + 0.01 * seed]))
        rows.append(row(seed, "a", False, -20.0, -12.0, [0, 0], [0, 0]))
        rows.append(row(seed, "b", True, -6.0, -5.5, [0.5, 0.5], [0.5, 0.5 + 0.001 * seed]))
        rows.append(row(seed, "c", True, -10.0, -6.0, [0.5, 0.5], [0.5, 0.5]))
    summary = adaptation.summarise(rows)
    a = summary["joints"]["a"]
    assert a["recovery"]["per_seed"] == pytest.approx([(-7.0 + 0.1 * s + 15.0) / 10.0 for s in range(3)])
    assert a["recovery"]["mean"] == pytest.approx((-6.9 + 15.0) / 10.0)  # the ratio of the seed means
    assert a["recovery"]["ci_low"] <= a["recovery"]["mean"] <= a["recovery"]["ci_high"]
    assert a["drop"]["mean"] == pytest.approx(2.0) and a["scratch"]["mean"] == pytest.approx(-12.0)
    assert a["entity_importance"]["p"][0] < 0.05  # entity 0 rose from 0.1 to 0.6 in every seed
    assert a["entity_importance"]["p_adjusted"][0] >= a["entity_importance"]["p"][0]
    faith = summary["faithfulness"]  # healthy importance a 1.0, b 0.2, c 0.6 vs drops 2.0, 0.2, 1.0
    assert faith["items"] == ["a", "b", "c"] and faith["spearman"] == pytest.approx(1.0)
    assert adaptation.recovery(-5.0, -5.0, -4.0) != adaptation.recovery(
        -5.0, -5.0, -4.0
    )  # NaN: nothing was lost


def test_the_section_says_which_joints_the_policy_stops_driving_and_which_it_reads():
    """Joint importance (each action's relevance) and entity importance are each tested for a
    change under adaptation, and the section names what moved, in the robot's names."""

    def row(seed, adapted):
        evals = [
            {"frame": 0, "return": -9.0, "entity_importance": [0.5, 0.5], "joint_importance": [1.0, 0.6]},
            {"frame": 9, "return": -4.0, "entity_importance": [0.5, 0.5 + 0.001 * seed],
             "joint_importance": [0.2 + 0.01 * seed, 0.6 + 0.001 * seed]},
        ]  # fmt: skip
        init = {"run_dir": f"s{seed}", "final_performance": -2.0} if adapted else None
        return {"seed": seed, "kind": "block", "target": "a", "status": "done", "final_performance": -4.0,
                "evals": evals, "init_from": init, "actions": ["a", "b"]}  # fmt: skip

    summary = adaptation.summarise([row(s, adapted) for s in range(4) for adapted in (True, False)])
    md = "\n".join(adaptation_report.section(summary, ["e0", "e1"], ["a", "b"], "env", "mlp", []))
    reads, drives = md.split("Which of its joints the policy drives")
    assert "- a broken: no significant change (n = 4)" in reads
    (line,) = [x for x in drives.splitlines() if x.startswith("- a broken:")]
    assert (
        line.startswith("- a broken: a fell (1.00 → 0.21,") and "b rose" not in line and "b fell" not in line
    )


def test_an_ensemble_of_adapting_runs_starts_each_member_from_its_own_source(sources, tmp_path):
    cfg = config("env=fetch_reach", "net=mlp", "setting=block:elbow_flex", f"init_from={sources}")
    out = train(cfg, {s: tmp_path / f"seed{s}" for s in (0, 1)})
    alone = train_run(
        config("env=fetch_reach", "net=mlp", "setting=block:elbow_flex", f"init_from={sources}", "seed=1"),
        tmp_path / "alone",
    )
    for seed in (0, 1):
        assert out[seed]["status"] == "done"
        assert out[seed]["init_from"]["run_dir"] == str(sources / f"fetch_reach/mlp/standard/seed{seed}")
        assert out[seed]["eval_curve"][0]["frame"] == 0
    assert [e["return"] for e in out[1]["eval_curve"]] == pytest.approx(
        [e["return"] for e in alone["eval_curve"]], rel=1e-5
    )


def test_recovery_agrees_in_sign_with_the_means_it_is_made_of():
    """The reviewer's case: one seed whose fault cost almost nothing makes the mean of per-seed
    ratios large and positive, while adapted is below broken on average."""
    before, fault, adapted = [-5.0, -7.0, -9.0], [-5.1, -10.0, -12.0], [-4.0, -11.0, -13.0]
    r = adaptation.recovery_of_means(before, fault, adapted)
    assert np.mean(r["per_seed"]) > 3  # what the old headline averaged
    assert r["mean"] == pytest.approx(
        (np.mean(adapted) - np.mean(fault)) / (np.mean(before) - np.mean(fault))
    )
    assert r["mean"] < 0 and np.sign(r["mean"]) == np.sign(np.mean(adapted) - np.mean(fault))
    free = adaptation.recovery_of_means([-5.0, -7.0, -9.0], [-4.9, -10.0, -12.0], adapted)
    assert free["free"] == [0] and np.isnan(free["per_seed"][0])  # that seed lost nothing
    same = adaptation.recovery_of_means([-5.0] * 3, [-9.0] * 3, [-7.0] * 3)
    assert same["mean"] == same["ci_low"] == same["ci_high"] == pytest.approx(0.5)
    assert np.isnan(adaptation.recovery_of_means(before[:2], fault[:2], adapted[:2])["ci_low"])  # n < 3

"""The run directory contract and collecting runs, on hand-made directories."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest
import yaml

from lrprl.analysis.collect import collect
from lrprl.analysis.report import faithfulness, summarise
from lrprl.runs import finding, run

pytestmark = pytest.mark.fast


def config(seed=0, setting="", net="mlp"):
    return {
        "env": {"name": "fetch_reach"},
        "net": {"kind": net},
        "ablation": {"kind": "standard", "entities": [], "joints": [], "mode": "lock"},
        "setting": setting,
        "seed": seed,
        "budget": {"total_frames": 10},
        "progress": True,
    }


def done_run(root, seed, setting, final, entities=("a", "b", "goal"), actions=("a", "b")):
    cfg = config(seed, setting)
    d = root / run.run_path_of(cfg)
    d.mkdir(parents=True)
    run.write_result(
        d,
        {
            "status": "done",
            "config": cfg,
            "config_hash": run.config_hash(cfg),
            "final_performance": final,
            "eval_curve": [{"frame": 1, "return": final}],
            "entities": list(entities),
            "actions": list(actions),
        },
    )
    return d


def test_config_hash_ignores_the_progress_bar_only():
    a, b = config(), config()
    b["progress"] = False
    assert run.config_hash(a) == run.config_hash(b) and len(run.config_hash(a)) == 16
    assert run.config_hash(a) != run.config_hash(config(seed=1))


def test_a_knob_added_later_keeps_the_hash_of_runs_made_before_it_at_its_default():
    made_before = config() | {"sac": {"gamma": 0.99, "alpha_init": 1.0}}
    now = config()
    now["sac"] = dict(made_before["sac"], target_entropy=None)
    assert run.config_hash(now) == run.config_hash(made_before)  # still resumes
    now["sac"]["target_entropy"] = -2.15
    assert run.config_hash(now) != run.config_hash(made_before)


def test_run_paths_and_the_conflict_rule(tmp_path):
    assert run.run_path_of(config(3, "block:elbow_flex")) == "fetch_reach/mlp/block-lock-elbow_flex/seed3"
    assert run.run_path_of(config()) == "fetch_reach/mlp/standard/seed0"
    d = done_run(tmp_path, 0, "", -5.0)
    assert run.check(d, run.config_hash(config()))["final_performance"] == -5.0
    assert run.check(tmp_path / "empty", "x") is None
    with pytest.raises(run.RunDirConflict, match="different config"):
        run.check(d, run.config_hash(config(seed=1)))
    (d / run.RESULT).write_text("{not json")
    assert run.read_result(d) is None and not list(d.glob("*.tmp"))


def test_find_and_collect_runs_in_every_state(tmp_path):
    done_run(tmp_path, 0, "", -5.0)
    done_run(tmp_path, 1, "occlude:goal", -9.0)
    killed = tmp_path / "fetch_reach/mlp/standard/seed1"
    (killed / ".hydra").mkdir(parents=True)
    (killed / ".hydra" / "config.yaml").write_text(yaml.safe_dump(config(1)))
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / run.RESULT).write_text("[1, 2]")
    assert finding.find_runs([tmp_path]) == sorted(
        [broken, *(p.parent for p in tmp_path.rglob("seed*/result.json"))]
    )
    assert finding.started_runs(tmp_path) == [killed]
    rows = {r["run_dir"]: r for r in collect([tmp_path])}
    assert rows[str(killed)]["status"] == "missing" and rows[str(broken)]["status"] == "unreadable"
    goal = rows[str(tmp_path / "fetch_reach/mlp/occlude-goal/seed1")]
    assert (goal["setting"], goal["kind"], goal["target"], goal["status"]) == (
        "occlude:goal",
        "occlude",
        "goal",
        "done",
    )
    with pytest.raises(FileNotFoundError):
        finding.find_runs([tmp_path / "nowhere"])


def test_summary_order_and_faithfulness_on_fixed_numbers(tmp_path):
    finals = {
        "standard": [-4.0, -5.0, -6.0],
        "occlude:goal": [-10.0, -11.0, -12.0],
        "occlude:b": [-8.0, -9.0, -10.0],
        "occlude:a": [-5.0, -6.0, -7.0],
    }
    for setting, values in finals.items():
        for seed, v in enumerate(values):
            done_run(tmp_path, seed, "" if setting == "standard" else setting, v)
    summary = summarise(collect([tmp_path]))
    # the robot's recorded order (a before b), not the alphabet of the setting names
    assert list(summary["settings"]) == ["standard", "occlude:a", "occlude:b", "occlude:goal"]
    a = summary["settings"]["occlude:a"]
    assert a["mean"] == pytest.approx(-6.0) and a["normalised"] == pytest.approx(1 - 1.0 / 5.0)
    assert summary["settings"]["occlude:b"]["normalised"] == pytest.approx(1 - 4.0 / 5.0)
    relevance = {
        "entities": ["a", "b", "goal"],
        "entity_importance": [0.2, 1.0, 0.5],
        "actions": [],
        "joint_importance": [],
    }
    faith = faithfulness(summary, relevance)["occlude"]
    assert faith["items"] == ["a", "b", "goal"] and faith["drop"] == pytest.approx([0.2, 0.8, 1.2])
    assert faith["spearman"] == pytest.approx(0.5) and faith["n"] == 3  # ranks (1, 3, 2) vs (1, 2, 3)


def test_the_report_app_imports_neither_torch_nor_mujoco():
    code = "import sys, lrprl.apps.report; print(sorted(m for m in ('torch', 'mujoco') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout.replace("'", '"')) == []


def test_a_run_is_judged_by_its_own_files_not_by_what_hydra_last_launched_there(tmp_path):
    d = done_run(tmp_path, 0, "", -5.0)
    (d / ".hydra").mkdir()
    (d / ".hydra" / "config.yaml").write_text(yaml.safe_dump(config(0)))
    assert [r["status"] for r in collect([tmp_path])] == ["done"]
    # a relaunch with another config: refused by the trainer, but Hydra rewrote .hydra/ first
    (d / ".hydra" / "config.yaml").write_text(yaml.safe_dump(config(0, "block:elbow_flex")))
    assert [r["status"] for r in collect([tmp_path])] == ["done"]  # the run there is intact
    result = run.read_result(d)
    result["final_performance"] = 3.0
    result["config"]["seed"] = 7  # edited by hand: the hash no longer matches
    run.write_result(d, result)
    (row,) = collect([tmp_path])
    assert row["status"] == "failed" and "hash" in row["error"]


@pytest.mark.parametrize(
    "key, value, message",
    [
        ("budget.total_frames", 0, "total_frames must be >= 1"),
        ("budget.total_frames", -5, "total_frames must be >= 1"),
        ("budget.frames_per_batch", 5000, "frames_per_batch must be in"),
        ("budget.final_k", 0, "final_k must be >= 1"),
        ("budget.eval_episodes", 0, "eval_episodes"),
        ("env.max_episode_steps", 0, "max_episode_steps must be >= 1"),
        ("sac.batch_size", 0, "batch_size must be >= 1"),
        ("sac.buffer_size", 10, "buffer_size must be >= sac.batch_size"),
        ("sac.lr", 0.0, "lr must be > 0"),
        ("sac.gamma", 1.5, "gamma"),
        ("net.gn_hidden", [], "one or more widths"),
        ("net.gn_hidden", [64, 0], "one or more widths"),
        ("net.gn_readout", "pooled", "net.gn_readout must be global or joint"),
        ("net.mlp_hidden", [0], "mlp_hidden"),
        ("net.mlp_hidden", [], "net.mlp_hidden must be one or more widths"),
        ("seed", -1, "seed"),
    ],
)
def test_out_of_range_values_are_refused(key, value, message):
    from hydra import compose, initialize_config_dir

    from lrprl.apps.train import CONF_DIR
    from lrprl.runs.checks import check_train

    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        good = run.plain_config(compose("train", overrides=["budget=smoke"]))
    check_train(good)
    section, _, field = key.rpartition(".")
    bad = json.loads(json.dumps(good))
    (bad[section] if section else bad)[field] = value
    with pytest.raises(ValueError, match=message):
        check_train(bad)


def test_a_result_copied_into_another_seeds_directory_is_a_mismatch_not_a_second_seed(tmp_path):
    seed0 = done_run(tmp_path, 0, "", -5.0)
    seed1 = seed0.parent / "seed1"
    seed1.mkdir()
    (seed1 / run.RESULT).write_text((seed0 / run.RESULT).read_text())  # no .hydra/: nothing else to go by
    other = tmp_path / "fetch_reach/mlp/occlude-goal/seed0"
    other.mkdir(parents=True)
    (other / run.RESULT).write_text((seed0 / run.RESULT).read_text())
    rows = {r["run_dir"]: r for r in collect([tmp_path])}
    assert rows[str(seed0)]["status"] == "done"
    assert (
        rows[str(seed1)]["status"] == "failed"
        and "seed 0's, in a directory of seed 1" in rows[str(seed1)]["error"]
    )
    assert rows[str(other)]["status"] == "failed" and "setting standard" in rows[str(other)]["error"]
    custom = tmp_path / "curves" / "mine"  # a directory of the user's own naming is not judged by its name
    custom.mkdir(parents=True)
    (custom / run.RESULT).write_text((seed0 / run.RESULT).read_text())
    assert finding.mismatch(custom, run.read_result(custom)) is None


def test_the_layout_has_one_owner_that_the_configs_and_the_trainer_use(tmp_path):
    from hydra import compose, initialize_config_dir

    from lrprl.apps.train import CONF_DIR
    from lrprl.runs.config import member_configs

    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        cfg = compose("train", overrides=["setting=block:wrist_roll", "seed=4"], return_hydra_config=True)
        adapt = compose(
            "train", overrides=["+experiment=demo_adaptation", "init_from=x"], return_hydra_config=True
        )
    assert cfg.hydra.run.dir == "runs/fetch_reach/gn/block-lock-wrist_roll/seed4"
    assert cfg.hydra.sweep.subdir == "fetch_reach/gn/block-lock-wrist_roll/seed4"
    assert adapt.hydra.sweep.subdir == "adapted/fetch_reach/gn/standard/seed0"
    job = config(seed=2) | {"ensemble": {"size": 2, "settings": []}}
    members = member_configs(job)
    in_layout = tmp_path / run.run_path_of(job)
    assert run.member_dirs(in_layout, job, members) == {2: in_layout, 3: in_layout.parent / "seed3"}
    mine = tmp_path / "mine"  # hydra.run.dir=mine: the members below it, not beside it
    assert run.member_dirs(mine, job, members) == {2: mine / "standard/seed2", 3: mine / "standard/seed3"}
    assert run.member_dirs(mine, config(seed=2), [config(seed=2)]) == {2: mine}
    pack = job | {"ensemble": {"size": 1, "settings": ["standard", "occlude:goal"]}, "setting": "standard"}
    assert run.member_dirs(in_layout, pack, member_configs(pack)) == {
        ("standard", 2): in_layout,
        ("occlude:goal", 2): in_layout.parent.parent / "occlude-goal/seed2",
    }


def test_the_report_adjusts_each_family_and_says_when_n_is_too_small(tmp_path):
    from statsmodels.stats.multitest import multipletests

    from lrprl.analysis.report import report
    from lrprl.analysis.stats import welch_p

    finals = {
        "standard": [-4.0, -5.0, -6.0, -4.5],
        "occlude:goal": [-10.0, -11.0, -12.0, -10.5],
        "occlude:b": [-5.0, -6.5, -6.0, -4.0],
        "occlude:a": [-5.0, -6.0],  # two seeds: no test
    }
    for setting, values in finals.items():
        for seed, v in enumerate(values):
            done_run(tmp_path / "sweep", seed, "" if setting == "standard" else setting, v)
    full = report([tmp_path / "sweep"], tmp_path / "out")["fetch_reach_mlp"]["summary"]
    s = full["settings"]
    raw = [welch_p(finals[n], finals["standard"]) for n in ("occlude:b", "occlude:goal")]
    assert [s[n]["p"] for n in ("occlude:b", "occlude:goal")] == pytest.approx(raw)
    holm = multipletests(raw, method="holm")[1]  # a is no test, so the family is b and goal
    assert [s[n]["p_adjusted"] for n in ("occlude:b", "occlude:goal")] == pytest.approx(holm)
    assert math.isnan(s["occlude:a"]["p"]) and s["occlude:a"]["seeds_needed"] is None
    md = (tmp_path / "out" / "report.md").read_text()
    assert "| occlude:a | 2 |" in md and "n too small" in md.split("| occlude:a | 2 |")[1].splitlines()[0]
    assert f"**{holm[1]:.3f}**" in md  # goal: significant after adjustment, in bold
    matrix = np.array(full["tests"]["occlude"]["p_adjusted"], dtype=float)
    assert np.allclose(matrix, matrix.T, equal_nan=True) and np.isnan(matrix[0, 1])  # a vs standard: no test

"""The committed studies: the FetchReachJoint laptop study (docs/results/fetch_reach_laptop/, #12),
the converged one (docs/results/fetch_reach_recipe/, #19, its phases committed apart) and the
Walker2d one (docs/results/walker2d_recipe/):
their experiments compose and validate, and each committed report is what lrprl-report makes of
the committed runs and relevance."""

import json
import os
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir

from lrprl.analysis.report import report
from lrprl.apps.train import CONF_DIR
from lrprl.runs.checks import check_job
from lrprl.runs.config import member_configs
from lrprl.runs.run import config_hash, plain_config
from lrprl.runs.sweep import job_overrides

ROOT = Path(__file__).resolve().parents[1]
STUDY = Path("docs/results/fetch_reach_laptop")  # relative: the report records its inputs' paths
RECIPE = Path("docs/results/fetch_reach_recipe")
WALKER = Path("docs/results/walker2d_recipe")
FAITH = [RECIPE / f"{net}_faithfulness" / "faithfulness.json" for net in ("gn", "mlp")]


def adaptation(mode: str) -> list[Path]:
    """The adaptation report's inputs, as publish.sh passes them: the adapted runs of one lock
    mode, and the evaluation's blocking runs of the same joints and seeds learnt from scratch."""
    adapted = sorted((ROOT / RECIPE / "adaptation/adapted/fetch_reach/mlp").glob(f"block-{mode}-*/seed*"))
    scratch = RECIPE / ("runs" if mode == "lock" else "lock_at_zero") / "fetch_reach/mlp"
    return [run.relative_to(ROOT) for run in adapted] + [scratch / r.parent.name / r.name for r in adapted]


STUDIES = {  # study: (sweeps, relevance, test-time faithfulness, report folder, runs), as publish.sh writes them
    "laptop": ([STUDY / "runs"], STUDY / "relevance.json", [], STUDY, 80),
    "converged": (
        [RECIPE / "runs"],
        RECIPE / "gn_explained" / "relevance.json",
        FAITH,
        RECIPE / "report",
        160,
    ),
    "walker2d": (
        [WALKER / "runs"],
        WALKER / "mlp256_explained" / "relevance.json",
        [WALKER / "mlp256_faithfulness" / "faithfulness.json"],
        WALKER / "report",
        70,
    ),
    "lock_at_zero": (
        [RECIPE / "runs/fetch_reach/mlp/standard", RECIPE / "lock_at_zero"],
        None,
        [],
        RECIPE / "lock_at_zero_report",
        40,
    ),
    **{
        f"adaptation_{mode}": (
            adaptation(mode),
            RECIPE / "adaptation_sources_explained" / "relevance.json",
            [],
            RECIPE / "adaptation_report" / mode,
            30,
        )
        for mode in ("lock", "lock_at_zero")
    },
}


def jobs(experiment: str, *overrides) -> list[dict]:
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        sweep = compose(
            "train", overrides=[f"+experiment={experiment}", *overrides], return_hydra_config=True
        )
        return [plain_config(compose("train", overrides=job)) for job in job_overrides(sweep)]


@pytest.mark.fast
@pytest.mark.parametrize("prefix, seeds, explained", [("study", 5, 3), ("converged", 10, 10)])
def test_the_studys_experiments_compose_into_the_runs_it_reports(prefix, seeds, explained):
    explanation = jobs(f"{prefix}_fetch_reach_explanation")
    assert sum(len(member_configs(j)) for j in explanation) == explained
    assert {j["net"]["kind"] for j in explanation} == {"gn"}
    evaluation = jobs(f"{prefix}_fetch_reach_evaluation")
    assert [len(member_configs(j)) for j in evaluation] == [40, 35, 5] * (seeds // 5)  # 3 packs x 5 seeds
    runs = set()
    for job in (*explanation, *evaluation):
        for m in check_job(job):
            assert m["env"]["gravity_compensation"] is True
            runs.add((m["net"]["kind"], m["setting"], m["seed"]))
    assert len(runs) == explained + 16 * seeds


@pytest.mark.fast
def test_the_converged_explanation_phase_is_the_committed_agents_config():
    """The experiment trains what docs/results/fetch_reach_recipe/gn/ holds, its 10 seeds: the
    same configs (the config hash, but for the sweep's name)."""
    members = [m for job in jobs("converged_fetch_reach_explanation") for m in member_configs(job)]
    assert sorted(m["seed"] for m in members) == list(range(10))
    assert sorted(p.name for p in (ROOT / RECIPE / "gn").glob("seed*")) == [f"seed{s}" for s in range(10)]
    for member in members:
        committed = json.loads((ROOT / RECIPE / "gn" / f"seed{member['seed']}" / "result.json").read_text())
        member = member | {"sweep_name": committed["config"]["sweep_name"]}
        assert config_hash(member) == committed["config_hash"], member["seed"]


@pytest.mark.fast
def test_the_walker2d_explanation_phase_is_the_committed_agents_config():
    """converged_walker2d_explanation trains what docs/results/walker2d_recipe/mlp256/ holds (the
    recipe's candidate 1, trained under the recipe's sweep name): 3 seeds, the same configs."""
    members = [m for job in jobs("converged_walker2d_explanation") for m in member_configs(job)]
    assert sorted(m["seed"] for m in members) == [0, 1, 2]
    for member in members:
        committed = json.loads(
            (ROOT / WALKER / "mlp256" / f"seed{member['seed']}" / "result.json").read_text()
        )
        assert committed["status"] == "done" and committed["config"]["env"]["max_episode_steps"] is None
        member = member | {"sweep_name": committed["config"]["sweep_name"]}
        assert config_hash(member) == committed["config_hash"], member["seed"]


@pytest.mark.fast
def test_the_walker2d_gn_run_is_the_committed_gn_agents_config():
    """walker2d_gn_explanation trains what docs/results/walker2d_recipe/gn64/ holds (trained under
    the recipe's sweep name): 3 GN 64/32 seeds, the same configs."""
    members = [m for job in jobs("walker2d_gn_explanation") for m in member_configs(job)]
    assert sorted(m["seed"] for m in members) == [0, 1, 2]
    for member in members:
        committed = json.loads((ROOT / WALKER / "gn64" / f"seed{member['seed']}" / "result.json").read_text())
        assert committed["status"] == "done" and committed["config"]["net"]["kind"] == "gn"
        member = member | {"sweep_name": committed["config"]["sweep_name"]}
        assert config_hash(member) == committed["config_hash"], member["seed"]


@pytest.mark.fast
def test_the_walker2d_evaluation_is_14_settings_by_5_seeds_in_shape_packs_and_two_halves():
    """converged_walker2d_evaluation: 70 runs on 200-step episodes in 3 packs of one network shape;
    its two halves (the make targets' seed / ensemble.size overrides) split the seeds 0-2 / 3-4."""
    evaluation = jobs("converged_walker2d_evaluation")
    assert [len(member_configs(j)) for j in evaluation] == [35, 5, 30]
    runs = {(m["setting"], m["seed"]) for j in evaluation for m in check_job(j)}
    assert len(runs) == 70 and {seed for _, seed in runs} == set(range(5))
    for overrides, seeds in ((["hydra.sweeper.params.seed=0", "ensemble.size=3"], {0, 1, 2}),
                             (["hydra.sweeper.params.seed=3", "ensemble.size=2"], {3, 4})):  # fmt: skip
        half = jobs("converged_walker2d_evaluation", *overrides)
        members = [m for j in half for m in check_job(j)]
        assert {m["seed"] for m in members} == seeds and len(members) == 14 * len(seeds)
        assert {m["env"]["max_episode_steps"] for m in members} == {200}
        assert {config_hash(m) for m in members} <= {config_hash(m) for j in evaluation for m in check_job(j)}


@pytest.mark.fast
def test_the_adaptation_phase_breaks_the_critical_joints_of_the_evaluations_agents():
    """converged_fetch_reach_adaptation: 3 joints x 2 lock modes x seeds 5-9, adapted from the
    evaluation's standard agents. Its comparison from scratch is the evaluation's committed
    blocking run of the same joint, mode and seed: the same config but for what adapting adds
    (init_from, init_buffer), the sweep's name and the relevance logged while it trains."""
    runs = {}
    for job in jobs("converged_fetch_reach_adaptation"):
        for m in check_job(job):
            runs[(m["ablation"]["mode"], m["setting"], m["seed"])] = m
    assert len(runs) == 30
    assert {k[0] for k in runs} == {"lock", "lock_at_zero"}
    assert {k[1] for k in runs} == {"block:elbow_flex", "block:wrist_flex", "block:forearm_roll"}
    assert {k[2] for k in runs} == set(range(5, 10))
    for (mode, setting, seed), m in runs.items():
        assert m["explain_during_training"] and m["init_buffer"] == "empty"
        assert m["init_from"] == "multirun/converged_fetch_reach_evaluation"
        folder = "runs" if mode == "lock" else "lock_at_zero"
        tag = f"block-{mode}-{setting.split(':')[1]}"
        committed = json.loads(
            (ROOT / RECIPE / folder / "fetch_reach/mlp" / tag / f"seed{seed}" / "result.json").read_text()
        )
        assert committed["status"] == "done" and not committed["config"]["init_from"]
        kept = ("sweep_name", "explain_during_training", "ensemble", "init_from", "init_buffer")
        scratch = m | {k: committed["config"][k] for k in kept}
        assert config_hash(scratch) == committed["config_hash"], (mode, setting, seed)


@pytest.mark.parametrize("study", list(STUDIES))
def test_the_committed_report_is_what_lrprl_report_makes_of_the_committed_runs(study, tmp_path, monkeypatch):
    sweeps, relevance, faithfulness, folder, n_runs = STUDIES[study]
    monkeypatch.chdir(ROOT)
    report(sweeps, tmp_path, relevance, faithfulness_paths=faithfulness)
    for name in ("runs.csv", "report.md"):
        assert (tmp_path / name).read_text() == (folder / name).read_text(), name
    assert {p.name for p in tmp_path.glob("*.png")} <= {p.name for p in folder.glob("*.png")}
    assert sum(len(list(s.rglob("result.json"))) for s in sweeps) == n_runs
    for runs in sweeps:
        assert not list(runs.rglob("*.mcap")) and not list(runs.rglob("checkpoints"))
    assert relevance is None or os.path.getsize(relevance) < 2_000_000


def _make_overrides(target: str) -> list[str]:
    """The overrides a Makefile target gives ``lrprl-train -m +experiment=…`` (read from the Makefile)."""
    lines = (ROOT / "Makefile").read_text().splitlines()
    recipe = lines[lines.index(next(x for x in lines if x.startswith(f"{target}:"))) + 1]
    words = recipe.split("+experiment=converged_walker2d_evaluation", 1)[1].split("$(LAUNCH)")[0].split()
    return [w.strip("'") for w in words]


@pytest.mark.fast
@pytest.mark.parametrize(
    "target, seeds",
    [("study-walker2d-evaluate-c", range(5, 8)), ("study-walker2d-evaluate-d", range(8, 10)),
     ("study-walker2d-evaluate-30", range(10, 30))],
)  # fmt: skip
def test_the_walker2d_evaluations_further_seeds_are_the_committed_runs_config_at_other_seeds(target, seeds):
    """Seeds 5-9 (and 10-29, the way to the paper's 30) with the committed config: each run's
    config is the committed seed-0 run's of its setting but for the seed."""
    base = {
        m["setting"]: m for j in jobs("converged_walker2d_evaluation") for m in check_job(j) if m["seed"] == 0
    }
    members = [
        m for j in jobs("converged_walker2d_evaluation", *_make_overrides(target)) for m in check_job(j)
    ]
    assert sorted({m["seed"] for m in members}) == list(seeds) and len(members) == 14 * len(seeds)
    for m in members:
        assert config_hash(m | {"seed": 0}) == config_hash(base[m["setting"]]), (m["setting"], m["seed"])

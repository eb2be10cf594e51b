"""The committed FetchReachJoint laptop study (docs/results/fetch_reach_laptop/, #12): its
experiments compose and validate, and its report is what lrprl-report makes of its runs."""

import os
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir

from lrprl.analysis.report import report
from lrprl.apps.train import CONF_DIR
from lrprl.config import check_one_shape, check_train, member_configs
from lrprl.envs import env_kwargs
from lrprl.run import plain_config
from lrprl.sweep import job_overrides

ROOT = Path(__file__).resolve().parents[1]
STUDY = Path("docs/results/fetch_reach_laptop")  # relative: the report records its inputs' paths


def jobs(experiment: str) -> list[dict]:
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        sweep = compose("train", overrides=[f"+experiment={experiment}"], return_hydra_config=True)
        return [plain_config(compose("train", overrides=job)) for job in job_overrides(sweep)]


@pytest.mark.fast
def test_the_studys_experiments_compose_into_the_runs_it_reports():
    explanation = jobs("study_fetch_reach_explanation")
    assert len(explanation) == 1 and explanation[0]["net"]["kind"] == "gn"
    evaluation = jobs("study_fetch_reach_evaluation")
    assert [len(member_configs(j)) for j in evaluation] == [40, 35, 5]  # 3 packs x 5 seeds
    runs = set()
    for job in (*explanation, *evaluation):
        check_train(job)
        members = member_configs(job)
        check_one_shape(members)
        for m in members:
            env_kwargs(m)
            assert m["env"]["gravity_compensation"] is True
            runs.add((m["net"]["kind"], m["setting"], m["seed"]))
    assert len(runs) == 3 + 16 * 5


def test_the_committed_report_is_what_lrprl_report_makes_of_the_committed_runs(tmp_path, monkeypatch):
    monkeypatch.chdir(ROOT)
    report([STUDY / "runs"], tmp_path, STUDY / "relevance.json")
    for name in ("runs.csv", "report.md"):
        assert (tmp_path / name).read_text() == (STUDY / name).read_text(), name
    assert {p.name for p in tmp_path.glob("*.png")} <= {p.name for p in STUDY.glob("*.png")}
    assert len(list((STUDY / "runs").rglob("result.json"))) == 80
    assert not list((STUDY / "runs").rglob("*.mcap")) and not list((STUDY / "runs").rglob("checkpoints"))
    assert os.path.getsize(STUDY / "relevance.json") < 2_000_000

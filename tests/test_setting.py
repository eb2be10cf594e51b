"""The ablation setting: parse / str / tag round trips, the kinds registry, validation."""

import pytest
from helpers import ROBOTS

from lrprl.envs import ROBOTS as REGISTRY
from lrprl.envs import entity_graph
from lrprl.envs.setting import KINDS, STANDARD, Setting, all_settings, of_config

pytestmark = pytest.mark.fast


@pytest.mark.parametrize("robot", ROBOTS)
def test_every_setting_round_trips_through_its_text_and_its_tag(robot):
    graph = entity_graph(robot)
    settings = all_settings(graph) + all_settings(graph, mode="zero_torque")
    settings.append(Setting("block", tuple(graph.action_names[:2]), "lock_at_zero"))
    for s in settings:
        assert Setting.parse(str(s), s.mode) == s
        assert Setting.from_tag(s.tag) == s
        assert s.validate(graph) is s
    assert len(all_settings(graph)) == 1 + len(graph.entities) + len(graph.action_names)


def test_names_tags_and_env_arguments():
    s = Setting.parse("block:foot+leg", "zero_torque")
    assert str(s) == "block:foot+leg" and s.tag == "block-zero_torque-foot+leg"
    assert s.env_kwargs() == {"block": ["foot", "leg"], "block_mode": "zero_torque"}
    o = Setting.parse("occlude:goal", "zero_torque")  # the mode is no part of an occlusion
    assert (
        o.tag == "occlude-goal"
        and o == Setting("occlude", ("goal",))
        and o.env_kwargs() == {"occlude": ["goal"]}
    )
    assert str(Setting()) == Setting().tag == STANDARD and Setting().env_kwargs() == {}
    assert list(KINDS) == ["occlude", "block"]


@pytest.mark.parametrize(
    "text, message",
    [
        ("none", "bad setting"),
        ("occlude:", "bad setting"),
        ("remove:torso", "bad setting"),
        ("occlude", "bad setting"),
    ],
)
def test_bad_setting_text(text, message):
    with pytest.raises(ValueError, match=message):
        Setting.parse(text)


def test_validation_lists_the_valid_names():
    graph = entity_graph("walker2d")
    with pytest.raises(ValueError, match="valid: torso, thigh"):
        Setting.parse("occlude:head").validate(graph)
    with pytest.raises(ValueError, match="valid: thigh, leg"):
        Setting.parse("block:torso").validate(graph)  # the torso has no actuator
    with pytest.raises(ValueError, match="repeated"):
        Setting.parse("block:foot+foot").validate(graph)
    with pytest.raises(ValueError, match="unknown block mode"):
        Setting("block", ("foot",), "glue")
    with pytest.raises(ValueError, match="needs at least one name"):
        Setting("block")


def test_of_config_reads_the_setting_or_the_ablation_group():
    group = {"kind": "standard", "entities": [], "joints": [], "mode": "lock"}
    assert of_config({"ablation": group, "setting": ""}) == Setting()
    assert of_config({"ablation": group, "setting": "occlude:torso"}) == Setting("occlude", ("torso",))
    block = {**group, "kind": "block", "joints": ["foot"], "mode": "zero_torque"}
    assert of_config({"ablation": block, "setting": ""}).tag == "block-zero_torque-foot"
    with pytest.raises(ValueError, match="not both"):
        of_config({"ablation": block, "setting": "standard"})
    with pytest.raises(ValueError, match=r"ablation.joints=\[...\]"):
        of_config({"ablation": {**block, "joints": []}, "setting": ""})


@pytest.mark.parametrize(
    "experiment, robot, seeds",
    [("fetch_reach_evaluation", "fetch_reach", 10)]
    + [(f"{r}_evaluation", r, 30) for r in REGISTRY if r != "fetch_reach"],
)
def test_evaluation_sweeps_generate_every_setting_of_their_robot(experiment, robot, seeds):
    from hydra import compose, initialize_config_dir

    from lrprl.apps.train import CONF_DIR
    from lrprl.runs.sweep import job_overrides

    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        cfg = compose("train", overrides=[f"+experiment={experiment}"], return_hydra_config=True)
    jobs = job_overrides(cfg)
    settings = {o.split("=", 1)[1].replace("\\", "") for job in jobs for o in job if o.startswith("setting=")}
    assert settings == {str(s) for s in all_settings(entity_graph(robot))}
    size = cfg.ensemble.size  # seeds packed into ensembles: one job per setting and K seeds
    assert size > 1 and len(jobs) == len(settings) * seeds // size
    assert {o for job in jobs for o in job if o.startswith("seed=")} == {
        f"seed={s}" for s in range(0, seeds, size)
    }


@pytest.mark.parametrize("robot", [r for r in REGISTRY if r != "fetch_reach"])
def test_every_locomotion_robot_has_an_explanation_experiment(robot):
    from hydra import compose, initialize_config_dir

    from lrprl.apps.train import CONF_DIR
    from lrprl.runs.sweep import job_overrides

    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        cfg = compose("train", overrides=[f"+experiment={robot}_explanation"], return_hydra_config=True)
    assert (
        cfg.env.name == robot
        and cfg.net.kind.name == "gn"
        and len(job_overrides(cfg)) == 10 // cfg.ensemble.size
    )

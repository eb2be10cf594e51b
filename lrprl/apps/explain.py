"""``lrprl-explain``: LRP heatmap and importances of trained runs. See conf/explain.yaml."""

from __future__ import annotations

import hydra
from omegaconf import OmegaConf

from lrprl.apps import one_line_errors, register
from lrprl.apps.schemas import ExplainConfig, explain_dir
from lrprl.apps.train import CONF_DIR
from lrprl.explain.agents import check_agents
from lrprl.runs.checks import check_keys
from lrprl.runs.finding import check_explainable
from lrprl.runs.run import check_output_dir, plain_config

register()


@hydra.main(version_base="1.3", config_path=CONF_DIR, config_name="explain")
def main(cfg) -> None:
    with one_line_errors("lrprl-explain", (ValueError, FileNotFoundError)):
        check_keys(plain_config(cfg), ExplainConfig)  # before torch loads
        if cfg.episodes < 1:
            raise ValueError(f"episodes={cfg.episodes}: must be at least 1")
        check_agents(cfg.agents, cfg.robot)
        out = check_output_dir(
            explain_dir(cfg.out, cfg.runs, cfg.agents), "out"
        )  # before a run's log is touched
        if cfg.runs or not cfg.agents:
            check_explainable(cfg.runs)  # a run found, done, with a policy: still before torch
    import torch

    from lrprl.explain.relevance import explain
    from lrprl.explain.relevance_files import importance_over_training
    from lrprl.lrp import make_rule
    from lrprl.runs.checkpoint import CheckpointError

    if cfg.torch_threads:
        torch.set_num_threads(cfg.torch_threads)
    with one_line_errors("lrprl-explain", (ValueError, FileNotFoundError, CheckpointError)):
        rule = OmegaConf.to_container(cfg.rule, enum_to_str=True)
        rule = make_rule(rule.pop("name"), **rule)
        report = explain(
            list(cfg.runs),
            out,
            cfg.episodes,
            rule,
            cfg.sign.name,
            cfg.log_to_runs,
            cfg.seed_at.name,
            list(cfg.agents),
            cfg.robot,
            cfg.seed_norm.name,
        )
    summarise(report)
    if cfg.training and importance_over_training(list(cfg.runs), out):
        print(f"  importance over training -> {out / 'importance_over_training.png'}")
    print(
        f"-> {out}/relevance.json, relevance.npz, heatmap.png, importance.png"
        + (", heatmap_seeds.png" if len(report["per_run"]) > 1 else "")
    )


if __name__ == "__main__":
    main()


def summarise(report: dict) -> None:
    """The console's summary of an explanation: the runs, the importances, the heatmap's readings."""
    from lrprl.analysis.heatmap_reading import describe, describe_counts

    print(
        f"explained {len(report['per_run'])} run(s) of {report['env']} ({report['net']}); skipped {len(report['skipped'])}"
    )
    for info in report["per_run"]:
        if "agent" in info:
            print(
                f"  {info['agent']}: {info['kind']}, explained at its {info['explained']} (action {info['action']}(loc))"
            )
    for skip in report["skipped"]:
        print(f"  skipped {skip['run_dir']}: {skip['reason']}")
    for entity, imp in zip(report["entities"], report["entity_importance"]):
        print(f"  {entity:<14} {imp:5.2f} {'#' * round(20 * imp)}")
    for line in describe(report["reading"], report["actions"]):  # the paper's Figure 1 readings
        print(f"  heatmap: {line}")
    if report["seed_agreement"]["agents"] > 1:
        for line in describe_counts(report["seed_agreement"]):  # and how many seeds show each
            print(f"  seeds: {line}")

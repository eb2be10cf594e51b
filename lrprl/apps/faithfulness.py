"""``lrprl-faithfulness``: test-time faithfulness of trained runs' explanations. See conf/faithfulness.yaml."""

from __future__ import annotations

import hydra

from lrprl.apps import one_line_errors, register
from lrprl.apps.schemas import FaithfulnessConfig, faithfulness_dir
from lrprl.apps.train import CONF_DIR
from lrprl.explain.agents import check_agents
from lrprl.runs.checks import check_keys
from lrprl.runs.finding import check_explainable
from lrprl.runs.run import check_output_dir, plain_config

register()


@hydra.main(version_base="1.3", config_path=CONF_DIR, config_name="faithfulness")
def main(cfg) -> None:
    with one_line_errors("lrprl-faithfulness", (ValueError, FileNotFoundError)):
        check_keys(plain_config(cfg), FaithfulnessConfig)  # before torch loads
        check_agents(cfg.agents, cfg.robot)
        out = check_output_dir(faithfulness_dir(cfg.out, cfg.runs, cfg.agents), "out")
        for name in ("episodes", "pool"):
            if cfg[name] < 1:
                raise ValueError(f"{name}={cfg[name]}: must be at least 1")
        if cfg.random_orders < 0 or cfg.max_states < 1:
            raise ValueError(
                f"random_orders={cfg.random_orders}, max_states={cfg.max_states}: need ≥ 0 and ≥ 1"
            )
        if not cfg.methods or not cfg.references:
            raise ValueError("methods and references must each name at least one")
        if cfg.runs or not cfg.agents:
            check_explainable(cfg.runs)  # a run found, done, with a policy: still before torch
    import torch

    from lrprl.explain.faithfulness import faithfulness
    from lrprl.runs.checkpoint import CheckpointError

    if cfg.torch_threads:
        torch.set_num_threads(cfg.torch_threads)
    with one_line_errors("lrprl-faithfulness", (ValueError, FileNotFoundError, CheckpointError)):
        summary = faithfulness(
            list(cfg.runs),
            out,
            cfg.episodes,
            [m.name for m in cfg.methods],
            [r.name for r in cfg.references],
            cfg.random_orders,
            cfg.max_states,
            cfg.pool,
            list(cfg.agents),
            cfg.robot,
        )
    print(
        f"{len(summary['agents'])} agent(s) of {summary['env']} ({summary['net']}); skipped {len(summary['skipped'])}"
    )
    for ref, s in summary["references"].items():
        print(f"  {ref} reference: return drop per entity (mean over agents)")
        for e, row in s["single"].items():
            print(f"    {e:<14} {row['mean']:8.2f}")
        print("    method / score: Spearman rho with the drop (seed means), magnitude gap")
        for key, m in s["methods"].items():
            print(f"    {key:<32} {m['rank']['spearman']:6.2f} {m['gap']['gap']:6.2f}")
    print(f"-> {out}/faithfulness.md, faithfulness.json, faithfulness_*.png, sensitivity_*.png")


if __name__ == "__main__":
    main()

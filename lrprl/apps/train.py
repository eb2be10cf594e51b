"""``lrprl-train``: train GN- or MLP-SAC agents (``-m`` for a sweep). See conf/train.yaml."""

from __future__ import annotations

import os
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig

from lrprl.apps import one_line_errors, register

CONF_DIR = str(
    Path(__file__).resolve().parents[1] / "conf"
)  # lrprl/conf: package data (the top-level conf/ links to it)
register()


def threads_per_job(hydra_cfg) -> int:
    """torch threads for one job: what the launcher gives it (joblib: cores // n_jobs;
    submitit: cpus_per_task), else 0 (torch's default)."""
    launcher = hydra_cfg.get("launcher") or {}
    if launcher.get("n_jobs"):
        n_jobs = int(launcher["n_jobs"])
        return max(1, (os.cpu_count() or 1) // (n_jobs if n_jobs > 0 else os.cpu_count() or 1))
    if launcher.get("cpus_per_task"):
        return int(launcher["cpus_per_task"])
    return 0


@hydra.main(version_base="1.3", config_path=CONF_DIR, config_name="train")
def main(cfg) -> float:
    hydra_cfg = HydraConfig.get()
    multirun = hydra_cfg.mode.name == "MULTIRUN"
    # (the config was checked before Hydra wrote anything: lrprl.runs.sweep.ValidateLaunch)
    from lrprl.runs.config import member_configs
    from lrprl.runs.run import RunDirConflict, RunLocked, done_results, plain_config

    with one_line_errors("lrprl-train", (ValueError, RunDirConflict, RunLocked), reraise=multirun):
        config = plain_config(cfg)
        results = done_results(hydra_cfg.runtime.output_dir, config, member_configs(config))
    if results is None:  # something to train
        import torch

        from lrprl.explain.relevance import during_training
        from lrprl.runs.checkpoint import CheckpointError
        from lrprl.sac import train_job

        if not cfg.torch_threads and multirun and threads_per_job(hydra_cfg):
            torch.set_num_threads(threads_per_job(hydra_cfg))
        errors = (ValueError, RunDirConflict, RunLocked, CheckpointError)
        with one_line_errors("lrprl-train", errors, reraise=multirun):
            results = train_job(cfg, hydra_cfg.runtime.output_dir, on_eval_of=during_training)
    finals = []
    for run_dir, result in results.items():
        final = result["final_performance"]
        shown = "- (no evaluation)" if final is None else f"{final:.3f}"
        print(f"{result['status']}: {result['frames']} frames, final performance {shown} -> {run_dir}")
        finals += [] if final is None else [final]
    return sum(finals) / len(finals) if finals else float("nan")  # Hydra's job return (for a sweeper)


if __name__ == "__main__":
    main()

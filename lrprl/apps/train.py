"""``lrprl-train``: train one GN- or MLP-SAC agent (``-m`` for a sweep). See conf/train.yaml."""

from __future__ import annotations

import os
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig

from lrprl.apps import one_line_errors
from lrprl.config import member_configs, register
from lrprl.setting import of_config

CONF_DIR = str(Path(__file__).resolve().parents[2] / "conf")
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
    import torch

    from lrprl.checkpoint import CheckpointError  # heavy imports after Hydra has validated the config
    from lrprl.ensemble import train_ensemble
    from lrprl.explain import during_training
    from lrprl.run import RunDirConflict, RunLocked, plain_config

    hydra_cfg = HydraConfig.get()
    multirun = hydra_cfg.mode.name == "MULTIRUN"
    if not cfg.torch_threads and multirun and threads_per_job(hydra_cfg):
        torch.set_num_threads(threads_per_job(hydra_cfg))
    run_dir = Path(hydra_cfg.runtime.output_dir)
    errors = (ValueError, RunDirConflict, RunLocked, CheckpointError)
    with one_line_errors("lrprl-train", errors, reraise=multirun):
        members = member_configs(plain_config(cfg))
        if len(members) == 1:  # a lone run is an ensemble of one (the stacked update is faster)
            dirs = {members[0]["seed"]: run_dir}
        else:  # an ensemble: member k in <setting>/seed<k>, the job's own directory is the first's
            packed = bool(cfg.ensemble.settings)
            dirs = {
                (c["setting"], c["seed"]) if packed else c["seed"]: (
                    run_dir.parent.parent / of_config(c).tag if packed else run_dir.parent
                )
                / f"seed{c['seed']}"
                for c in members
            }
        results = train_ensemble(cfg, dirs, on_eval_of=during_training)
    for key, result in results.items():
        print(
            f"{result['status']}: {result['frames']} frames, final performance {result['final_performance']:.3f}"
            f" -> {dirs[key]}"
        )
    return sum(r["final_performance"] for r in results.values()) / len(results)


if __name__ == "__main__":
    main()

"""``lrprl-train``: train one GN- or MLP-SAC agent (``-m`` for a sweep). See conf/train.yaml."""

from __future__ import annotations

from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig

from lrprl.config import register

CONF_DIR = str(Path(__file__).resolve().parents[2] / "conf")
register()


@hydra.main(version_base="1.3", config_path=CONF_DIR, config_name="train")
def main(cfg) -> float:
    from lrprl.sac import train  # heavy imports after Hydra has validated the config

    run_dir = Path(HydraConfig.get().runtime.output_dir)
    result = train(cfg, run_dir)
    print(
        f"{result['status']}: {result['frames']} frames, final performance {result['final_performance']:.3f}"
        f" -> {run_dir}"
    )
    return result["final_performance"]


if __name__ == "__main__":
    main()

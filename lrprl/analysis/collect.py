"""Collect the runs of one or more sweeps into a tidy table, whatever state each run is in."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import yaml

from lrprl.sac import RESULT, setting_of

COLUMNS = [
    "run_dir", "env", "net", "setting", "kind", "target", "seed", "status",
    "frames", "final_performance", "final_success", "config_hash", "error",
]  # fmt: skip


def _row_from_config(run_dir: Path, config: dict, status: str, result: dict | None) -> dict:
    setting = setting_of(config)
    kind, _, target = setting.partition(":")
    result = result or {}
    return {
        "run_dir": str(run_dir),
        "env": config["env"]["name"],
        "net": config["net"]["kind"],
        "setting": setting,
        "kind": "standard" if setting == "standard" else kind,
        "target": target,
        "seed": config["seed"],
        "status": status,
        "frames": result.get("frames"),
        "final_performance": result.get("final_performance"),
        "final_success": result.get("final_success"),
        "config_hash": result.get("config_hash"),
        "error": result.get("error"),
        "eval_curve": [e["return"] for e in result.get("eval_curve", [])],
    }


def collect(sweeps) -> list[dict]:
    """One row per run directory under ``sweeps``: finished ones from ``result.json``; jobs that
    Hydra started but that never wrote one (killed, or failed before training) from their
    ``.hydra/config.yaml``, with status ``missing``."""
    rows, seen = [], set()
    for sweep in map(Path, sweeps):
        if not sweep.is_dir():
            raise FileNotFoundError(f"{sweep}: no such sweep directory")
        for result_path in sorted(sweep.rglob(RESULT)):
            try:
                result = json.loads(result_path.read_text())
                rows.append(
                    _row_from_config(result_path.parent, result["config"], result.get("status", "?"), result)
                )
            except (ValueError, KeyError) as e:
                rows.append({"run_dir": str(result_path.parent), "status": "unreadable", "error": str(e)})
            seen.add(result_path.parent.resolve())
        for cfg_path in sorted(sweep.rglob(".hydra/config.yaml")):
            run_dir = cfg_path.parent.parent
            if run_dir.resolve() in seen:
                continue
            try:
                config = yaml.safe_load(cfg_path.read_text())
                if "budget" not in config:  # an lrprl-explain/-report output, not a training job
                    continue
                rows.append(
                    _row_from_config(
                        run_dir, config, "missing", {"error": "no result.json (killed or failed early)"}
                    )
                )
            except Exception as e:  # noqa: BLE001
                rows.append({"run_dir": str(run_dir), "status": "unreadable", "error": str(e)})
    return rows


def write_csv(rows: list[dict], path: Path) -> None:
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS, extrasaction="ignore")
        w.writeheader()
        for row in rows:
            w.writerow({k: row.get(k) for k in COLUMNS})

"""Collect the runs of one or more sweeps into a tidy table, whatever state each run is in."""

from __future__ import annotations

import csv
from collections import Counter
from pathlib import Path

from lrprl.envs.setting import STANDARD, of_config
from lrprl.runs.finding import find_runs, launched_config, mismatch, started_runs
from lrprl.runs.run import RESULT, read_result

COLUMNS = [
    "run_dir", "env", "net", "setting", "kind", "target", "seed", "status",
    "frames", "final_performance", "final_success", "config_hash", "error",
]  # fmt: skip


def _row_from_config(run_dir: Path, config: dict, status: str, result: dict | None) -> dict:
    setting = of_config(config)
    result = result or {}
    return {
        "run_dir": str(run_dir),
        "env": config["env"]["name"],
        "net": config["net"]["kind"],
        "setting": str(setting),
        "kind": setting.kind,
        "target": "+".join(setting.names) if setting.kind != STANDARD else "",
        "seed": config["seed"],
        "status": status,
        "frames": result.get("frames"),
        "final_performance": result.get("final_performance"),
        "final_success": result.get("final_success"),
        "config_hash": result.get("config_hash"),
        "error": result.get("error"),
        "eval_curve": [e["return"] for e in result.get("eval_curve", [])],
        "entities": result.get("entities"),
        "actions": result.get("actions"),
        "evals": result.get("eval_curve", []),
        "init_from": result.get("init_from") or config.get("init_from"),
    }


def collect(sweeps) -> list[dict]:
    """One row per run directory under ``sweeps``: finished ones from ``result.json``; jobs that
    Hydra started but that never wrote one (killed, or failed before training) from their
    ``.hydra/config.yaml``, with status ``missing``."""
    rows = []
    for sweep in map(Path, sweeps):
        if not sweep.is_dir():
            raise FileNotFoundError(f"{sweep}: no such sweep directory")
        for run_dir in find_runs([sweep]):
            result = read_result(run_dir)
            try:
                row = _row_from_config(run_dir, result["config"], result.get("status", "?"), result)
                wrong = mismatch(run_dir, result)
                if wrong:  # never counted as done
                    row.update(status="failed", error=wrong)
                rows.append(row)
            except (TypeError, ValueError, KeyError) as e:
                error = f"unreadable {RESULT}" if result is None else f"{type(e).__name__}: {e}"
                rows.append({"run_dir": str(run_dir), "status": "unreadable", "error": error})
        for run_dir in started_runs(sweep):
            try:
                config = launched_config(run_dir)
                if "budget" not in config:  # an lrprl-explain/-report output, not a training job
                    continue
                missing = {"error": f"no {RESULT} (killed or failed early)"}
                rows.append(_row_from_config(run_dir, config, "missing", missing))
            except Exception as e:  # any damage: reported in the row
                rows.append({"run_dir": str(run_dir), "status": "unreadable", "error": str(e)})
    return rows


def reportable(sweeps, alpha: float = 0.05) -> list[dict]:
    """:func:`collect`'s rows, refused in one line (``ValueError``) where a report could not be
    made: a significance level outside (0, 1), no run at all, or no run done. Light (no numpy,
    no statistics): ``lrprl-report`` checks its inputs with it before its heavy imports."""
    if not 0 < alpha < 1:
        raise ValueError(f"alpha={alpha}: the significance level must be in (0, 1)")
    rows = collect(sweeps)
    if not rows:
        raise ValueError(f"no runs under {', '.join(map(str, sweeps))}")
    if not any(r["status"] == "done" for r in rows):
        statuses = Counter(r["status"] for r in rows)
        first = next((r for r in rows if r.get("error")), rows[0])
        raise ValueError(
            f"nothing to report under {', '.join(map(str, sweeps))}: no run is done "
            f"({', '.join(f'{n} {s}' for s, n in sorted(statuses.items()))}; e.g. {first['run_dir']}: "
            f"{first.get('error') or first['status']})"
        )
    return rows


def write_csv(rows: list[dict], path: Path) -> None:
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS, extrasaction="ignore")
        w.writeheader()
        for row in rows:
            w.writerow({k: row.get(k) for k in COLUMNS})

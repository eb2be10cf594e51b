"""The evaluation-phase report (paper §4.2, Figures 2 and 3): one section per (env, net).

For each group of runs: a table of settings (final performance mean ± 95 % CI over seeds,
normalised by the standard setting), pairwise p-value matrices for occlusions and blockings,
and — given an explanation (``relevance.json``) — the faithfulness of LRP: rank correlation
between each entity's (joint's) importance and the performance drop when it is occluded
(blocked). Failed, diverged and missing runs are listed, never dropped silently.
"""

from __future__ import annotations

import json
import math
from collections import defaultdict
from pathlib import Path

import numpy as np

from lrprl.analysis import adaptation, adaptation_report, faithfulness_report, stats
from lrprl.analysis.collect import reportable, write_csv
from lrprl.analysis.figures import evaluation_figure
from lrprl.analysis.sections import CORRECTION_NAMES, explanation_section, group_section
from lrprl.envs.setting import KINDS, Setting
from lrprl.runs.run import env_folder


def _robot_order(rows: list[dict]) -> dict[str, list[str]]:
    """Ablation kind → target names in the robot's order, as the runs recorded them."""
    for r in rows:
        if r.get("entities") and r.get("actions"):
            return {k.name: r[k.recorded] for k in KINDS.values()}
    return {}


def summarise(
    rows: list[dict], method: str = "welch", correction: str = "holm", alpha: float = stats.ALPHA
) -> dict:
    """Per setting statistics, p-value matrices and the expected-but-absent runs of one group.

    Each ablation kind's settings against standard are one family of tests, adjusted together
    (``correction``), and so is each kind's pairwise matrix; every setting also gets Hedges' g
    against standard with its CI and the seeds per group an 80 %-power test would need."""
    done = [r for r in rows if r["status"] == "done" and r["final_performance"] is not None]
    by_setting: dict[str, list[dict]] = defaultdict(list)
    for r in done:
        by_setting[r["setting"]].append(r)
    standard = [r["final_performance"] for r in by_setting.get("standard", [])]
    std_mean = float(np.mean(standard)) if standard else math.nan
    settings = {}
    order = _robot_order(rows)
    for name, runs in sorted(by_setting.items(), key=lambda kv: Setting.parse(kv[0]).order(order)):
        settings[name] = _setting_stats(runs, std_mean)
    groups = {}
    for kind in KINDS:
        names = (
            ["standard", *(s for s in settings if s.startswith(kind + ":"))] if "standard" in settings else []
        )
        if len(names) > 1:
            groups[kind] = stats.kind_tests({n: settings[n] for n in names}, method, correction, alpha)
    seeds = sorted({r["seed"] for r in rows if "seed" in r})
    present = {(r["setting"], r["seed"]) for r in rows if "setting" in r}
    all_settings = sorted({r["setting"] for r in rows if "setting" in r})
    absent = [f"{s} seed {k}" for s in all_settings for k in seeds if (s, k) not in present]
    problems = [r for r in rows if r["status"] != "done"]
    return {
        "settings": settings,
        "tests": groups,
        "method": method,
        "alpha": alpha,
        "absent": absent,
        "problems": problems,
    }


def _setting_stats(runs: list[dict], std_mean: float) -> dict:
    """One setting's seeds: final performance mean, CI, relative to standard, its mean curve."""
    finals = [r["final_performance"] for r in runs]
    m, lo, hi = stats.mean_ci(finals)
    curves = [r["eval_curve"] for r in runs if r.get("eval_curve")]
    n = min(map(len, curves)) if curves else 0
    return {
        "n": len(finals),
        "seeds": sorted(r["seed"] for r in runs),
        "mean": m,
        "ci_low": lo,
        "ci_high": hi,
        "normalised": stats.normalised(m, std_mean),
        "normalised_ci": [stats.normalised(lo, std_mean), stats.normalised(hi, std_mean)],
        "finals": finals,
        "curve": np.mean([c[:n] for c in curves], 0).tolist() if n else [],
    }


def faithfulness(summary: dict, relevance: dict | None) -> dict:
    """Rank correlation of LRP importance with the performance drop, for entities and joints."""
    if relevance is None:
        return {}
    out = {}
    for kind, names, imp in (
        (k.name, relevance[k.recorded], relevance[k.importance]) for k in KINDS.values()
    ):
        pairs = [
            (name, imp[i], 1 - summary["settings"][f"{kind}:{name}"]["normalised"])
            for i, name in enumerate(names)
            if f"{kind}:{name}" in summary["settings"]
        ]
        if pairs:
            corr = stats.rank_correlation([p[1] for p in pairs], [p[2] for p in pairs])
            out[kind] = {
                "items": [p[0] for p in pairs],
                "importance": [p[1] for p in pairs],
                "drop": [p[2] for p in pairs],
                **corr,
            }
    return out


def _settings_line(sweeps, rows, method: str, correction: str, alpha: float) -> str:
    return (
        f"Sweeps: {', '.join(map(str, sweeps))}. Runs: {len(rows)} "
        f"({sum(r['status'] == 'done' for r in rows)} done). Test: {method}; p-values adjusted per family "
        f"({correction}: {CORRECTION_NAMES[correction]}), significance at adjusted p ≤ {alpha}; "
        f"no test below {stats.MIN_N} seeds per group."
    )


def report(
    sweeps,
    out: Path,
    relevance_path=None,
    method: str = "welch",
    correction: str = "holm",
    alpha: float = stats.ALPHA,
    faithfulness_paths=(),
) -> dict:
    """Write runs.csv, report.json, report.md and the figures for ``sweeps`` into ``out``; with
    ``faithfulness_paths`` (lrprl-faithfulness ``faithfulness.json`` files) their test-time sections."""
    if correction not in stats.CORRECTIONS:
        raise ValueError(f"unknown correction {correction!r}; valid: {', '.join(stats.CORRECTIONS)}")
    rows = reportable(sweeps, alpha)
    relevance = _read_relevance(relevance_path, {r.get("env") for r in rows}) if relevance_path else None
    test_time = [_read_faithfulness(p) for p in faithfulness_paths]
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)  # only once the inputs are good
    write_csv(rows, out / "runs.csv")
    groups: dict[tuple, list] = defaultdict(list)
    for r in rows:
        groups[(r.get("env", "?"), r.get("net", "?"))].append(r)
    md = ["# lrprl report", "", _settings_line(sweeps, rows, method, correction, alpha), ""]
    if relevance is not None:
        md += explanation_section(relevance, relevance_path, out)
    full = {}
    for (env, net), group in sorted(groups.items()):
        if any(r.get("init_from") for r in group):  # an adaptation sweep
            key, (summary, section) = (
                f"{env}_{net}_adaptation",
                _adaptation(group, relevance, env, net, out, correction, alpha),
            )
        else:
            key, (summary, section) = (
                f"{env}_{net}",
                _evaluation(group, relevance, env, net, out, method, correction, alpha),
            )
        full[key], md = summary, md + section
    for summary in test_time:  # figures named per env and net: two sections do not overwrite each other
        tag = f"{env_folder(summary['env'])}_{summary['net']}"
        names = faithfulness_report.figures(summary, out, f"{summary['env']} {summary['net'].upper()}", tag)
        md += faithfulness_report.section(summary, names)
        full[f"test_time_faithfulness_{tag}"] = summary
    (out / "report.md").write_text("\n".join(md))
    (out / "report.json").write_text(json.dumps(full, indent=2, default=str))
    return full


def _evaluation(
    group: list[dict], relevance, env: str, net: str, out: Path, method: str, correction: str, alpha: float
):
    """The evaluation section of one (env, net) group: its statistics, figure and markdown."""
    summary = summarise(group, method, correction, alpha)
    rel = relevance if relevance is not None and relevance.get("env") == env else None
    faith = faithfulness(summary, rel)
    figure = out / f"evaluation_{env_folder(env)}_{net}.png"
    evaluation_figure(summary, rel, figure, f"{env} ({net.upper()} agents)")
    problems = [
        {k: p.get(k) for k in ("run_dir", "setting", "seed", "status", "error")} for p in summary["problems"]
    ]
    full = {
        "summary": {k: v for k, v in summary.items() if k != "problems"},
        "faithfulness": faith,
        "problems": problems,
    }
    return full, group_section(env, net, summary, faith, figure)


def _adaptation(group: list[dict], relevance, env: str, net: str, out: Path, correction: str, alpha: float):
    """The fault-adaptation section (lrprl.analysis.adaptation) of one (env, net) group."""
    rel = relevance if relevance is not None and relevance.get("env") == env else None
    summary = adaptation.summarise(group, rel, correction, alpha)
    entities = next((r["entities"] for r in group if r.get("entities")), [])
    actions = next((r["actions"] for r in group if r.get("actions")), [])
    tag, title = f"{env}_{net}", f"{env} ({net.upper()} agents): fault adaptation"
    names = adaptation_report.figures(summary, entities, actions, out, tag, title)
    md = adaptation_report.section(summary, entities, actions, env, net, names)
    problems = [r for r in group if r["status"] != "done"]
    if problems:
        md += ["Runs not in the statistics:", ""]
        md += [
            f"- {p.get('setting', '?')} seed {p.get('seed', '?')}: **{p['status']}** — {p.get('error') or ''} (`{p['run_dir']}`)"
            for p in problems
        ]
        md.append("")
    return summary, md


def _read_relevance(path, envs: set) -> dict:
    """An lrprl-explain ``relevance.json`` of one of the swept robots."""
    try:
        relevance = json.loads(Path(path).read_text())
        env = relevance["env"]
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise ValueError(
            f"relevance={path}: not an lrprl-explain relevance.json ({type(e).__name__}: {e})"
        ) from None
    if env not in envs:
        raise ValueError(
            f"relevance={path} explains {env}, but the sweeps hold {', '.join(sorted(map(str, envs)))}"
        )
    return relevance


def _read_faithfulness(path) -> dict:
    """An lrprl-faithfulness ``faithfulness.json``, without its per-agent detail."""
    try:
        summary = json.loads(Path(path).read_text())
        summary["references"], summary["entities"]  # noqa: B018 (the keys the section reads)
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise ValueError(
            f"faithfulness={path}: not an lrprl-faithfulness faithfulness.json ({type(e).__name__}: {e})"
        ) from None
    summary.pop("per_run", None)
    return summary

"""report.md's sections of the evaluation phase: the explanation (Figure 1 and its numbers) and
one section per (env, net) group (the settings table with its tests, faithfulness, the figure,
the runs left out)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from lrprl.analysis.figures import heatmap_figure
from lrprl.envs.setting import KINDS

CORRECTION_NAMES = {"holm": "Holm", "bh": "Benjamini–Hochberg", "none": "none"}


def _test_cells(s: dict, alpha: float) -> str:
    """The test columns of a setting's row: g [CI], p, adjusted p (bold when significant), n."""
    g, (lo, hi) = s["hedges_g"], s["hedges_g_ci"]
    if math.isnan(s["p"]):
        return f"| {_fmt(g, 2)} [{_fmt(lo, 2)}, {_fmt(hi, 2)}] | n too small | n too small | — |"
    adjusted = _fmt(s["p_adjusted"])
    if s["p_adjusted"] <= alpha:
        adjusted = f"**{adjusted}**"
    needed = s["seeds_needed"] if s["seeds_needed"] is not None else "—"
    return f"| {_fmt(g, 2)} [{_fmt(lo, 2)}, {_fmt(hi, 2)}] | {_fmt(s['p'])} | {adjusted} | {needed} |"


def _fmt(x, digits=3):
    return "—" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{digits}f}"


def explanation_section(relevance: dict, relevance_path, out: Path) -> list[str]:
    """Figure 1 from ``relevance.json``, and its report.md section."""
    heatmap_figure(
        np.array(relevance["heatmap"]),
        relevance["actions"],
        relevance["entities"],
        out / "heatmap.png",
        f"{relevance['env']} {relevance['net'].upper()}: LRP relevance (Figure 1)",
    )
    return [
        "## Explanation (Figure 1)",
        "",
        f"From `{relevance_path}` ({len(relevance['per_run'])} seeds × {relevance['episodes']} episodes).",
        "",
        "![heatmap](heatmap.png)",
        "",
        *_relevance_tables(relevance),
    ]


def _relevance_tables(relevance: dict) -> list[str]:
    """The heatmap's numbers (action × entity, each row scaled to its maximum |relevance|), the
    row's largest entity, and the entity and joint importances the faithfulness scores rank."""
    entities, actions = relevance["entities"], relevance["actions"]
    md = [
        "| action \\ entity | " + " | ".join(entities) + " | highest |",
        "|---" * (len(entities) + 2) + "|",
    ]
    for action, row in zip(actions, relevance["heatmap"]):
        md.append(
            f"| {action} | " + " | ".join(f"{x:.2f}" for x in row) + f" | {entities[int(np.argmax(row))]} |"
        )
    md += [
        "",
        "Entity importance: "
        + ", ".join(f"{e} {x:.2f}" for e, x in zip(entities, relevance["entity_importance"])),
        "",
        "Joint importance: "
        + ", ".join(f"{j} {x:.2f}" for j, x in zip(actions, relevance["joint_importance"])),
        "",
    ]
    return md


def group_section(env, net, summary: dict, faith: dict, figure: Path) -> list[str]:
    """report.md's section of one (env, net) group: the settings table, p-values, faithfulness,
    the figure and the runs left out."""
    md = [
        f"## {env}, {net.upper()} agents",
        "",
        "| setting | seeds | final performance (mean) | 95 % CI | relative to standard "
        "| Hedges' g vs standard [95 % CI] | p | adjusted p | seeds for 80 % power |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, s in summary["settings"].items():
        md.append(
            f"| {name} | {s['n']} | {_fmt(s['mean'])} | [{_fmt(s['ci_low'])}, {_fmt(s['ci_high'])}] | {_fmt(s['normalised'])} "
            + ("| — | — | — | — |" if "p" not in s else _test_cells(s, summary["alpha"]))
        )
    md += [
        "",
        f"Bold: adjusted p ≤ {summary['alpha']} (settings against standard, one family per ablation kind). "
        f"Seeds for 80 % power: per group, for Welch's test of that setting alone at α = {summary['alpha']} if the observed means and "
        "spreads were the truth (a corrected family needs more).",
        "",
    ]
    for kind, f in faith.items():
        what = f"{KINDS[kind].target} ({KINDS[kind].label})"  # e.g. "joint (blocking)"
        md += [
            f"Retraining faithfulness per {what} — *what the task needs*: the explanation's importance against "
            f"the drop of agents retrained with that {KINDS[kind].label} (the test-time section, where present, "
            f"asks what the explained agents use): Spearman ρ = {_fmt(f['spearman'])} (95 % bootstrap CI "
            f"[{_fmt(f['ci_low'])}, {_fmt(f['ci_high'])}], permutation p = {_fmt(f['spearman_permutation_p'])}, "
            f"n = {f['n']}), Kendall τ = {_fmt(f['kendall'])}.",
            "",
        ]
    if figure.exists():
        md += [f"![evaluation]({figure.name})", ""]
    if summary["problems"] or summary["absent"]:
        md += ["Runs not in the statistics:", ""]
        md += [
            f"- {p.get('setting', '?')} seed {p.get('seed', '?')}: **{p['status']}** — {p.get('error') or ''} (`{p['run_dir']}`)"
            for p in summary["problems"]
        ]
        md += [f"- {a}: **absent** (no job directory)" for a in summary["absent"]]
        md.append("")
    return md

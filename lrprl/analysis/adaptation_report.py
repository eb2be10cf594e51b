"""The fault-adaptation section of the report: its figures and its markdown, from
:func:`lrprl.analysis.adaptation.summarise`."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from lrprl.analysis import stats
from lrprl.analysis.figures import bars, plt, save


def figures(
    summary: dict, entities: list[str], actions: list[str], out: Path, tag: str, title: str
) -> list[str]:
    """``adaptation_<tag>.png`` (performance and recovery per joint, importance vs drop) and
    ``adaptation_importance_<tag>.png`` (importance right after the fault vs after adaptation,
    and over adaptation, per broken joint). Returns the file names written."""
    joints = list(summary["joints"])
    if not joints:
        return []
    fig, (perf, rec, scatter) = plt.subplots(1, 3, figsize=(18, 4.8))
    width = 0.2
    for i, (name, color) in enumerate(
        (("before", "C0"), ("fault", "C3"), ("adapted", "C2"), ("scratch", "C7"))
    ):
        s = [summary["joints"][j][name] for j in joints]
        means = np.array([x["mean"] for x in s])
        err = np.nan_to_num(
            np.abs(np.array([[m - x["ci_low"], x["ci_high"] - m] for m, x in zip(means, s)]).T)
        )
        perf.bar(
            np.arange(len(joints)) + (i - 1.5) * width,
            means,
            width,
            yerr=err,
            color=color,
            label=name,
            capsize=2,
        )
    perf.set_xticks(range(len(joints)), [j.replace("_", " ") for j in joints], rotation=45, ha="right")
    perf.set_title("return: healthy, broken (no training), adapted, from scratch")
    perf.legend(fontsize=8)
    r = [summary["joints"][j]["recovery"] for j in joints]
    means = np.array([x["mean"] for x in r])
    err = np.nan_to_num(np.abs(np.array([[m - x["ci_low"], x["ci_high"] - m] for m, x in zip(means, r)]).T))
    bars(rec, joints, means, err, "recovery ratio (0: none, 1: healthy again)", "recovery", color="C2")
    faith = summary["faithfulness"]
    if "items" in faith:
        scatter.scatter(faith["importance"], faith["drop"])
        for name, x, y in zip(faith["items"], faith["importance"], faith["drop"]):
            scatter.annotate(name.replace("_", " "), (x, y), fontsize=8)
        scatter.set_title(f"importance before the fault vs immediate drop: ρ = {faith['spearman']:.2f}")
    scatter.set_xlabel("joint importance (healthy)")
    scatter.set_ylabel("immediate drop")
    fig.suptitle(title)
    save(fig, out / f"adaptation_{tag}.png", dpi=110)
    _importance_grid(summary, entities, out / f"adaptation_importance_{tag}.png", title)
    return [f"adaptation_{tag}.png", f"adaptation_importance_{tag}.png"]


def _importance_grid(summary: dict, entities: list[str], path: Path, title: str) -> None:
    joints = list(summary["joints"])
    fig, axes = plt.subplots(2, len(joints), figsize=(4.2 * len(joints), 7.5), squeeze=False)
    for col, j in enumerate(joints):
        s = summary["joints"][j]
        change, top, bottom = s["entity_importance"], axes[0, col], axes[1, col]
        if change is not None:
            x = np.arange(len(entities))
            top.bar(x - 0.2, change["before"], 0.4, label="right after the fault", color="C3")
            top.bar(x + 0.2, change["after"], 0.4, label="after adaptation", color="C2")
            for c, p in enumerate(change.get("p_adjusted", change["p"])):
                if p <= summary.get("alpha", stats.ALPHA):
                    top.text(c, max(change["before"][c], change["after"][c]), "*", ha="center")
            top.set_xticks(x, [e.replace("_", " ") for e in entities], rotation=60, ha="right", fontsize=7)
            top.legend(fontsize=7)
        top.set_title(f"{j.replace('_', ' ')} broken: entity importance")
        curve = s["entity_importance_curve"]
        if curve["frames"]:
            for c, e in enumerate(entities):
                bottom.plot(curve["frames"], [m[c] for m in curve["mean"]], label=e.replace("_", " "))
            bottom.set_xlabel("frames of adaptation")
            bottom.legend(fontsize=6)
        bottom.set_title("importance over adaptation")
    fig.suptitle(title + f" — * adjusted paired p ≤ {summary.get('alpha', stats.ALPHA)}")
    save(fig, path, dpi=100)


def section(
    summary: dict, entities: list[str], actions: list[str], env: str, net: str, figure_names: list[str]
) -> list[str]:
    """report.md's adaptation section, with how to read it."""
    fmt = lambda x: "–" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.3g}"  # noqa: E731
    md = [
        f"## Fault adaptation: {env}, {net.upper()} agents",
        "",
        "How to read this: each row is a joint broken (blocked) in the trained standard agents. *healthy* is",
        "their final return before the fault, *broken* the same policy on the broken robot before any",
        "training, *adapted* after training on under the fault, *scratch* the same fault learnt from",
        "nothing with the same budget. *recovery* = (adapted − broken) / (healthy − broken) of the seed",
        "means, with a bootstrap 95 % CI over seeds: 0 means no recovery, 1 back to healthy. *drop* =",
        "(healthy − broken) / |healthy|: what the fault cost at once. p-values are adjusted over the",
        f"broken joints ({summary.get('correction', 'holm')}); below 3 seeds there is no test.",
        "",
        "| broken joint | seeds | healthy | broken | adapted | scratch | recovery [95 % CI] | drop "
        "| adapted vs scratch p | adjusted p |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    md += [_joint_row(j, s, fmt) for j, s in summary["joints"].items()]
    free = [f"{j} (seeds {', '.join(str(s['seeds'][i]) for i in s['recovery']['free'])})"
            for j, s in summary["joints"].items() if s["recovery"]["free"]]  # fmt: skip
    if free:
        md += ["", "The fault cost nothing (broken ≥ healthy) in: " + "; ".join(free) + "."]
    alpha = summary.get("alpha", stats.ALPHA)
    md += [
        "",
        "Substitution (importance right after the fault → after adaptation; paired t-test over seeds,",
        f"adjusted over every broken joint × item, adjusted p ≤ {alpha}). What the policy reads (entity",
        "importance):",
        "",
    ]
    md += _substitution(summary, entities, "entity_importance")
    md += ["", "Which of its joints the policy drives (joint importance: each action's relevance):", ""]
    md += _substitution(summary, actions, "joint_importance")
    md += ["", _faithfulness_line(summary["faithfulness"], fmt)]
    md += [""] + [f"![adaptation]({name})" for name in figure_names] + [""]
    return md


def _faithfulness_line(faith: dict, fmt) -> str:
    """Does a joint's importance before the fault predict what breaking it costs at once?"""
    if "spearman" not in faith:
        return f"Faithfulness under faults: needs ≥ 3 broken joints with a healthy importance ({faith['source']})."
    return (
        f"Faithfulness under faults: Spearman ρ between a joint's importance before the fault ({faith['source']}) and the "
        f"immediate drop when it breaks = {fmt(faith['spearman'])} (95 % bootstrap CI [{fmt(faith['ci_low'])}, "
        f"{fmt(faith['ci_high'])}], permutation p = {fmt(faith['spearman_permutation_p'])}, n = {faith['n']}), "
        f"Kendall τ = {fmt(faith['kendall'])}."
    )


def _substitution(summary: dict, names: list[str], key: str) -> list[str]:
    """One line per broken joint: the items (``key``: entity or joint importance) whose
    importance changed under adaptation."""
    lines = []
    for j, s in summary["joints"].items():
        change = s[key]
        if change is None:
            lines.append(f"- {j}: no importance logged (train with explain_during_training=true)")
            continue
        if change["n"] < stats.MIN_N:
            lines.append(f"- {j} broken: n too small (n = {change['n']})")
            continue
        moved = [
            f"{e} {'rose' if a > b else 'fell'} ({b:.2f} → {a:.2f}, p = {p:.3f}, adjusted {q:.3f})"
            for e, b, a, p, q in zip(
                names, change["before"], change["after"], change["p"], change["p_adjusted"]
            )
            if q <= summary.get("alpha", stats.ALPHA)
        ]
        lines.append(
            f"- {j} broken: "
            + ("; ".join(moved) if moved else "no significant change")
            + f" (n = {change['n']})"
        )
    return lines


def _joint_row(j: str, s: dict, fmt) -> str:
    """A broken joint's row of the adaptation table."""
    r = s["recovery"]
    p = (fmt(s["adapted_vs_scratch_p"]), fmt(s.get("adapted_vs_scratch_p_adjusted")))
    if math.isnan(s["adapted_vs_scratch_p"]):
        p = ("n too small", "n too small")
    return (
        f"| {j} | {len(s['seeds'])} | {fmt(s['before']['mean'])} | {fmt(s['fault']['mean'])} | {fmt(s['adapted']['mean'])} "
        f"| {fmt(s['scratch']['mean'])} | {fmt(r['mean'])} [{fmt(r['ci_low'])}, {fmt(r['ci_high'])}] "
        f"| {fmt(s['drop']['mean'])} | {p[0]} | {p[1]} |"
    )

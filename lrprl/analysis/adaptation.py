"""The fault-adaptation report (paper §1, §5): break a joint of a trained robot, let it adapt,
and read what the explanation says changed.

An adaptation sweep holds, per broken joint j and seed k, an *adapted* run (``init_from``: the
standard agent of seed k, trained on under ``block:j``) and a *scratch* run (the same fault,
trained from nothing). From their ``result.json`` files, per joint:

* performance ``p_before`` (the source run's final performance, healthy robot), ``p_fault`` (the
  source policy on the broken robot, before any training: the adapted run's frame-0 evaluation),
  ``p_adapted`` (its final performance), ``p_scratch``;
* recovery ratio per seed ``ρ_k = (p_adapted − p_fault) / (p_before − p_fault)`` — 0: no recovery,
  1: back to healthy — mean with a Student-t 95 % CI over seeds; immediate drop
  ``d_k = (p_before − p_fault) / |p_before|``;
* substitution: each entity's (joint's) LRP importance right after the fault (frame 0, the old
  policy) against after adaptation (the last evaluation), paired t-test over seeds;
* importance over adaptation: the importances logged at every evaluation, mean over seeds;
* a second faithfulness score: Spearman's ρ (bootstrap CI) between a joint's importance before the
  fault (the healthy policy: ``relevance.json`` if given, else the sources' last evaluation) and the
  immediate drop when it breaks.

Pure Python + scipy; no torch, no MuJoCo.
"""

from __future__ import annotations

import math
import warnings
from collections import defaultdict
from pathlib import Path

import numpy as np
from scipy import stats as sps

from lrprl.analysis import stats
from lrprl.analysis.figures import bars, plt


def _per_seed(runs: list[dict]) -> dict[int, dict]:
    return {r["seed"]: r for r in runs if r["status"] == "done"}


def recovery(before: float, fault: float, adapted: float) -> float:
    """``(p_adapted − p_fault) / (p_before − p_fault)``; NaN when the fault cost nothing."""
    lost = before - fault
    return (adapted - fault) / lost if abs(lost) > 1e-12 else math.nan


def _importance_change(adapted: dict[int, dict], key: str) -> dict | None:
    """Importance right after the fault vs after adaptation, paired over seeds."""
    pairs = [
        (r["evals"][0][key], r["evals"][-1][key])
        for r in adapted.values()
        if r["evals"] and key in r["evals"][0] and key in r["evals"][-1] and r["evals"][0]["frame"] == 0
    ]
    if not pairs:
        return None
    before, after = (np.array([p[i] for p in pairs], dtype=float) for i in (0, 1))
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # identical pairs: p is NaN, said as such
        p = [
            float(sps.ttest_rel(after[:, c], before[:, c]).pvalue) if len(pairs) > 1 else math.nan
            for c in range(before.shape[1])
        ]
    return {"before": before.mean(0).tolist(), "after": after.mean(0).tolist(), "p": p, "n": len(pairs)}


def _curve(adapted: dict[int, dict], key: str) -> dict:
    """Mean importance over seeds at each evaluation frame."""
    by_frame = defaultdict(list)
    for r in adapted.values():
        for e in r["evals"]:
            if key in e:
                by_frame[e["frame"]].append(e[key])
    frames = sorted(by_frame)
    return {"frames": frames, "mean": [np.mean(by_frame[f], 0).tolist() for f in frames]}


def summarise_joint(adapted_runs: list[dict], scratch_runs: list[dict]) -> dict:
    """Everything the report says about one broken joint (module docstring)."""
    adapted, scratch = _per_seed(adapted_runs), _per_seed(scratch_runs)
    before, fault, final, ratios, drops = [], [], [], [], []
    for r in adapted.values():
        source = r["init_from"] or {}
        if not r["evals"] or r["evals"][0]["frame"] != 0 or source.get("final_performance") is None:
            continue
        b, f, a = source["final_performance"], r["evals"][0]["return"], r["final_performance"]
        before.append(b), fault.append(f), final.append(a)
        ratios.append(recovery(b, f, a))
        drops.append((b - f) / abs(b) if b else math.nan)
    scratch_final = [r["final_performance"] for r in scratch.values()]
    out = {
        name: _mean_ci(v)
        for name, v in (("before", before), ("fault", fault), ("adapted", final), ("scratch", scratch_final))
    }
    out["recovery"] = _mean_ci([x for x in ratios if not math.isnan(x)])
    out["drop"] = _mean_ci([x for x in drops if not math.isnan(x)])
    out["adapted_vs_scratch_p"] = stats.welch_p(final, scratch_final)
    out["seeds"] = sorted(adapted)
    for key in ("entity_importance", "joint_importance"):
        out[key] = _importance_change(adapted, key)
        out[key + "_curve"] = _curve(adapted, key)
    return out


def _mean_ci(values) -> dict:
    m, lo, hi = stats.mean_ci(values)
    return {"mean": m, "ci_low": lo, "ci_high": hi, "n": len(values), "values": list(values)}


def summarise(rows: list[dict], relevance: dict | None = None) -> dict:
    """Per broken joint: :func:`summarise_joint`; plus the fault-faithfulness score."""
    blocked = [r for r in rows if r.get("kind") == "block"]
    joints = _ordered({r["target"] for r in blocked}, rows)
    per_joint = {
        j: summarise_joint(
            [r for r in blocked if r["target"] == j and r.get("init_from")],
            [r for r in blocked if r["target"] == j and not r.get("init_from")],
        )
        for j in joints
    }
    return {"joints": per_joint, "faithfulness": _fault_faithfulness(per_joint, rows, relevance)}


def _ordered(names: set, rows: list[dict]) -> list[str]:
    order = next((r["actions"] for r in rows if r.get("actions")), [])
    return sorted(names, key=lambda n: (order.index(n) if n in order else len(order), n))


def _healthy_importance(rows: list[dict], relevance: dict | None) -> tuple[dict[str, float], str]:
    """Each joint's importance before any fault: from ``relevance.json``, else the mean over the
    adapted runs' sources of their last logged evaluation."""
    if relevance is not None:
        return dict(zip(relevance["actions"], relevance["joint_importance"])), "relevance.json"
    actions = next((r["actions"] for r in rows if r.get("actions")), [])
    sources = {}
    for r in rows:
        src = r.get("init_from") or {}
        if "joint_importance" in src:
            sources[src["run_dir"]] = src["joint_importance"]
    if not sources or not actions:
        return {}, "none logged"
    return dict(zip(actions, np.mean(list(sources.values()), 0).tolist())), f"{len(sources)} source runs"


def _fault_faithfulness(per_joint: dict, rows: list[dict], relevance: dict | None) -> dict:
    importance, source = _healthy_importance(rows, relevance)
    pairs = [
        (j, importance[j], s["drop"]["mean"])
        for j, s in per_joint.items()
        if j in importance and not math.isnan(s["drop"]["mean"])
    ]
    if len(pairs) < 3:
        return {"n": len(pairs), "source": source}
    corr = stats.rank_correlation([p[1] for p in pairs], [p[2] for p in pairs])
    return {
        "items": [p[0] for p in pairs],
        "importance": [p[1] for p in pairs],
        "drop": [p[2] for p in pairs],
        "source": source,
        **corr,
    }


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
    fig.tight_layout()
    fig.savefig(out / f"adaptation_{tag}.png", dpi=110)
    plt.close(fig)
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
            for c, p in enumerate(change["p"]):
                if p <= 0.05:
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
    fig.suptitle(title + " — * paired p ≤ 0.05")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def section(summary: dict, entities: list[str], env: str, net: str, figure_names: list[str]) -> list[str]:
    """report.md's adaptation section, with how to read it."""
    fmt = lambda x: "–" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.3g}"  # noqa: E731
    md = [
        f"## Fault adaptation: {env}, {net.upper()} agents",
        "",
        "How to read this: each row is a joint broken (blocked) in the trained standard agents. *healthy* is",
        "their final return before the fault, *broken* the same policy on the broken robot before any",
        "training, *adapted* after training on under the fault, *scratch* the same fault learnt from",
        "nothing with the same budget. *recovery* = (adapted − broken) / (healthy − broken): 0 means no",
        "recovery, 1 back to healthy. *drop* = (healthy − broken) / |healthy|: what the fault cost at once.",
        "",
        "| broken joint | seeds | healthy | broken | adapted | scratch | recovery [95 % CI] | drop | adapted vs scratch p |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for j, s in summary["joints"].items():
        r = s["recovery"]
        md.append(
            f"| {j} | {len(s['seeds'])} | {fmt(s['before']['mean'])} | {fmt(s['fault']['mean'])} | {fmt(s['adapted']['mean'])} "
            f"| {fmt(s['scratch']['mean'])} | {fmt(r['mean'])} [{fmt(r['ci_low'])}, {fmt(r['ci_high'])}] "
            f"| {fmt(s['drop']['mean'])} | {fmt(s['adapted_vs_scratch_p'])} |"
        )
    md += [
        "",
        "Substitution (entity importance right after the fault → after adaptation; paired t-test over seeds, p ≤ 0.05):",
        "",
    ]
    md += _substitution(summary, entities)
    faith = summary["faithfulness"]
    md.append("")
    if "spearman" in faith:
        md.append(
            f"Faithfulness under faults: Spearman ρ between a joint's importance before the fault ({faith['source']}) and the "
            f"immediate drop when it breaks = {fmt(faith['spearman'])} (95 % bootstrap CI [{fmt(faith['ci_low'])}, "
            f"{fmt(faith['ci_high'])}], n = {faith['n']}), Kendall τ = {fmt(faith['kendall'])}."
        )
    else:
        md.append(
            f"Faithfulness under faults: needs ≥ 3 broken joints with a healthy importance ({faith['source']})."
        )
    md += [""] + [f"![adaptation]({name})" for name in figure_names] + [""]
    return md


def _substitution(summary: dict, entities: list[str]) -> list[str]:
    """One line per broken joint: the entities whose importance changed under adaptation."""
    lines = []
    for j, s in summary["joints"].items():
        change = s["entity_importance"]
        if change is None:
            lines.append(f"- {j}: no importance logged (train with explain_during_training=true)")
            continue
        moved = [
            f"{e} {'rose' if a > b else 'fell'} ({b:.2f} → {a:.2f}, p = {p:.3f})"
            for e, b, a, p in zip(entities, change["before"], change["after"], change["p"])
            if p <= 0.05
        ]
        lines.append(
            f"- {j} broken: "
            + ("; ".join(moved) if moved else "no significant change")
            + f" (n = {change['n']})"
        )
    return lines

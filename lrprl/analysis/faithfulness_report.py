"""Test-time faithfulness across agents (seeds): the summary, its report section and figures.

Per reference: each entity's return drop when the agents see it at the reference (the mean over
agents of each agent's paired mean drop, Student-t 95 % CI over agents; how many agents' own
episode CI lies above 0), the action change; per attribution method and score: Spearman's ρ of
its importance with the drop (mean over agents [CI], and on the seed means), the deletion
curves' AOPC and its excess over random orders (mean over agents [CI]).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from scipy import stats

from lrprl.analysis.figures import _label, heatmap_figure, plt, save
from lrprl.analysis.resampling import order_p
from lrprl.analysis.stats import magnitude_gap, mean_ci_fields, rank_correlation, spearman

PAPER = "lrp_epsilon/signed"  # the paper's explanation: LRP-ε (≈ LRP-0), signed importance


def _ci(values, bounds=(-np.inf, np.inf)) -> dict:
    """Mean and Student-t 95 % CI over agents (the missing left out), clipped to ``bounds``."""
    return mean_ci_fields([v for v in values if v is not None and not np.isnan(v)], bounds)


def _bootstrap(values, n_resamples: int = 2000, seed: int = 0) -> dict:
    """Mean with a percentile-bootstrap 95 % CI (over agents)."""
    x = np.asarray([v for v in values if not np.isnan(v)], float)
    out = {"mean": float(x.mean()) if x.size else math.nan, "ci_low": math.nan, "ci_high": math.nan}
    if x.size >= 2 and np.ptp(x) > 0:
        ci = stats.bootstrap((x,), np.mean, n_resamples=n_resamples, method="percentile",
                             random_state=np.random.default_rng(seed)).confidence_interval  # fmt: skip
        out["ci_low"], out["ci_high"] = float(ci.low), float(ci.high)
    elif x.size >= 2:
        out["ci_low"] = out["ci_high"] = out["mean"]
    return out


def _pooled_order_p(values, randoms, n_resamples: int = 20_000, seed: int = 0) -> float:
    """One-sided p of the agents' mean AOPC against the means of one random order per agent."""
    rng = np.random.default_rng(seed)
    null = np.mean([rng.choice(r, n_resamples) for r in randoms], 0)
    return float((1 + np.sum(null >= np.mean(values))) / (1 + n_resamples))


def _method(runs: list[dict], key: str, drops: np.ndarray, change: np.ndarray) -> dict:
    """One method / score: its metrics per agent and pooled over the agents."""
    method, score = key.split("/")
    imp = np.array([run["importance"][method][score] for run in runs])
    per_agent, excess, action_excess = [], [], []
    for a, run in enumerate(runs):
        d = run["deletion"]
        per_agent.append({  # point values (the CIs and p-values are the pooled ones')
            "spearman": spearman(imp[a], drops[a]),
            "spearman_action": spearman(imp[a], change[a]),
            "gap": magnitude_gap(imp[a], drops[a], n_resamples=0)["gap"],
            "aopc": d["aopc"][key], "aopc_p": order_p(d["aopc"][key], d["random_aopc"]),
            "action_aopc": d["action_aopc"][key],
            "action_aopc_p": order_p(d["action_aopc"][key], d["random_action_aopc"]),
        })  # fmt: skip
        excess.append(d["aopc"][key] - float(np.mean(d["random_aopc"])))
        action_excess.append(d["action_aopc"][key] - float(np.mean(d["random_action_aopc"])))
    return {
        "importance": imp.mean(0).tolist(),
        "rank": rank_correlation(imp.mean(0), drops.mean(0)),  # pooled: on the seed means
        "rank_action": rank_correlation(imp.mean(0), change.mean(0)),
        "gap": magnitude_gap(imp.mean(0), drops.mean(0)),
        "gap_action": magnitude_gap(imp.mean(0), change.mean(0)),
        "rho_agents": _ci([p["spearman"] for p in per_agent], (-1, 1)),
        "excess": _bootstrap(excess)
        | {
            "p": _pooled_order_p([p["aopc"] for p in per_agent], [r["deletion"]["random_aopc"] for r in runs])
        },
        "action_excess": _bootstrap(action_excess)
        | {
            "p": _pooled_order_p(
                [p["action_aopc"] for p in per_agent], [r["deletion"]["random_action_aopc"] for r in runs]
            )
        },
        "curve": np.mean([run["deletion"]["curves"][key] for run in runs], 0).tolist(),
        "per_agent": per_agent,
    }


def summarise(per_run: list[dict]) -> dict:
    """The metrics of :func:`lrprl.explain.faithfulness.agent_faithfulness`'s measurements, per agent and
    pooled over the agents (seeds)."""
    first = per_run[0]
    entities = first["entities"]
    out = {
        "entities": entities,
        "actions": first["actions"],
        "episodes": first["episodes"],
        "agents": [{k: r.get(k) for k in ("run_dir", "seed", "return", "success", "steps")} for r in per_run],
        "references": {},
    }
    for ref in first["references"]:
        runs = [r["references"][ref] for r in per_run]
        drops = np.array([[run["single"][e]["drop"] for e in entities] for run in runs])
        change = np.array([run["action_change"]["norm"] for run in runs])
        single = {
            e: {
                **_ci(drops[:, c]),
                "agents_dropping": int(sum(run["single"][e]["ci_low"] > 0 for run in runs)),
                "action_change": float(change[:, c].mean()),
            }
            for c, e in enumerate(entities)
        }
        randoms = np.array([run["deletion"]["random_curves"] for run in runs])  # [agents, R, C+1]
        out["references"][ref] = {
            "single": single,
            "sensitivity": np.mean([run["action_change"]["matrix"] for run in runs], 0).tolist(),
            "methods": {key: _method(runs, key, drops, change) for key in runs[0]["deletion"]["aopc"]},
            "random_aopc": _ci([float(np.mean(run["deletion"]["random_aopc"])) for run in runs]),
            "random_action_aopc": _ci(
                [float(np.mean(run["deletion"]["random_action_aopc"])) for run in runs]
            ),
            "random_curve": randoms.mean((0, 1)).tolist(),
            "random_band": [randoms.mean(0).min(0).tolist(), randoms.mean(0).max(0).tolist()],
        }
    return out


def meets_target(m: dict, measure: str = "return") -> bool:
    """The bar a method must clear to be offered as faithful to a measure (``return``: the
    return drop; ``action``: the action change): Spearman's ρ on the seed means ≥ 0.85 with its
    CI's lower bound > 0.5, and a magnitude gap ≤ 0.15."""
    r, g = (m["rank"], m["gap"]) if measure == "return" else (m["rank_action"], m["gap_action"])
    return bool(r["spearman"] >= 0.85 and r["ci_low"] > 0.5 and g["gap"] <= 0.15)


def _f(x, digits=2) -> str:
    return "—" if x is None or (isinstance(x, float) and np.isnan(x)) else f"{x:.{digits}f}"


def _cell(c: dict, digits=2) -> str:
    return f"{_f(c['mean'], digits)} [{_f(c['ci_low'], digits)}, {_f(c['ci_high'], digits)}]"


def figures(summary: dict, out: Path, title: str, tag: str = "") -> dict[str, str]:
    """Per reference: the drops beside LRP's importance and the deletion curves
    (``faithfulness_<tag_><ref>.png``), and the action sensitivity matrix (``sensitivity_<tag_><ref>.png``)."""
    entities, actions, names = summary["entities"], summary["actions"], {}
    tag = f"{tag}_" if tag else ""
    for ref, s in summary["references"].items():
        names[ref] = f"faithfulness_{tag}{ref}.png"
        faithfulness_figure(
            s, entities, f"{title}: test-time faithfulness ({ref} reference)", out / names[ref]
        )
        sens = np.array(s["sensitivity"])
        heat = sens / np.clip(sens.max(-1, keepdims=True), 1e-300, None)
        heatmap_figure(heat, actions, entities, out / f"sensitivity_{tag}{ref}.png",
                       f"{title}: |Δ action| with the entity at its {ref} (per action / max)")  # fmt: skip
    return names


def faithfulness_figure(s: dict, entities, title: str, path: Path):
    """Left: each entity's return drop [CI] with LRP-ε's importance (scaled to the largest drop);
    right: the deletion curves of the magnitude scores and the paper's, over the random orders."""
    fig, (a, b) = plt.subplots(1, 2, figsize=(6 + 0.9 * len(entities), 4.2))
    x = np.arange(len(entities))
    mean = np.array([s["single"][e]["mean"] for e in entities])
    low = np.array([s["single"][e]["ci_low"] for e in entities])
    high = np.array([s["single"][e]["ci_high"] for e in entities])
    err = None if np.isnan(low).all() else np.vstack([mean - low, high - mean])
    a.bar(x, mean, yerr=err, capsize=3, color="C3", label="return drop (the entity at the reference)")
    if PAPER in s["methods"]:
        lrp = np.array(s["methods"][PAPER]["importance"]) * max(mean.max(), 1e-9)
        a.plot(x, lrp, "ko", label="LRP-ε importance (scaled to the largest drop)")
    a.axhline(0, color="0.5", lw=0.8)
    a.set_xticks(x, [_label(e) for e in entities], rotation=45, ha="right")
    a.set_ylabel("return drop")
    a.set_title("one entity replaced")
    a.legend(fontsize=7)
    k = np.arange(len(entities) + 1)
    lo, hi = s["random_band"]
    b.fill_between(k, lo, hi, color="0.85", label="random orders (range)")
    b.plot(k, s["random_curve"], color="0.4", ls="--", label="random orders (mean)")
    for i, (key, m) in enumerate(s["methods"].items()):
        if key.endswith("/magnitude") or key == PAPER:
            b.plot(k, m["curve"], marker=".", color=plt.cm.tab20(i % 20), label=key)
    b.set_xlabel("entities replaced (most important first)")
    b.set_ylabel("mean return")
    b.set_title("deletion curves")
    b.legend(fontsize=6, ncol=2)
    fig.suptitle(title)
    return save(fig, path)


def _rank(r: dict) -> str:
    return (
        f"{_f(r['spearman'])} [{_f(r['ci_low'])}, {_f(r['ci_high'])}] p {_f(r['spearman_permutation_p'], 3)}"
    )


def _gap(g: dict) -> str:
    return f"{_f(g['gap'])} [{_f(g['ci_low'])}, {_f(g['ci_high'])}] p {_f(g['permutation_p'], 3)}"


def _excess(e: dict, digits=2) -> str:
    return f"{_cell(e, digits)} p {_f(e['p'], 3)}"


def section(summary: dict, figures: dict[str, str]) -> list[str]:
    """The report.md section: which question it answers, then per reference the entities' drops
    and the methods' table."""
    entities = summary["entities"]
    n = len(summary["agents"])
    md = [
        f"## Test-time faithfulness: what the trained agents use ({summary['env']}, {summary['net'].upper()} agents)",
        "",
        "The evaluation phase retrains agents without an entity and so answers *what the task needs* "
        "(can it be learned without this input?). This section answers *what the explained agents "
        f"use*: {n} agent(s), each run for {summary['episodes']} paired episodes (the same seeds, so the "
        "same goals, in every condition) with one entity replaced by a reference in what it sees (the "
        "world unchanged): `zero` (what LRP-0 measures against) or `mean` (the entity's mean over the "
        "agent's own states). Drop: unperturbed return − perturbed return, mean over agents [95 % CI "
        "over agents]; 'agents': those whose own paired-episode CI lies above 0; |Δa|: the mean norm of "
        "the deterministic action's change on the unperturbed states.",
        "",
    ]
    for ref, s in summary["references"].items():
        md += _reference_section(ref, s, figures[ref], entities, n)
    return md


def _reference_section(ref: str, s: dict, figure: str, entities: list[str], n: int) -> list[str]:
    """One reference's part: the entities' drops, then the methods' table."""
    md = [f"### Reference: {ref}", "", f"![faithfulness]({figure})", ""]
    md += [
        "| entity | return drop [CI] | agents | \\|Δa\\| | LRP-ε importance |",
        "|---|---|---|---|---|",
    ]
    paper = s["methods"].get(PAPER, {}).get("importance")
    for c, e in enumerate(entities):
        row = s["single"][e]
        imp = _f(paper[c]) if paper else "—"
        md.append(
            f"| {e} | {_cell(row)} | {row['agents_dropping']}/{n} | {_f(row['action_change'], 3)} | {imp} |"
        )
    md += [
        "",
        "Each method's entity importance (on the same states) against the drops: rank "
        "faithfulness, Spearman's ρ on the seed means [paired bootstrap CI] and its permutation p, "
        "and its mean over agents [t CI]; magnitude faithfulness, the mean gap between the "
        "normalised importance and the normalised drop [bootstrap CI] (permutation p: a gap as "
        "small under random pairings); ρ with |Δa|; deletion (entities replaced cumulatively, "
        "most important first), the AOPC of the return and of |Δa| above random orders' "
        f"(return: {_cell(s['random_aopc'])}; |Δa|: {_cell(s['random_action_aopc'], 3)}), mean "
        "over agents [bootstrap CI], p against one random order per agent. 'meets': ρ ≥ 0.85 "
        "with the CI's lower bound > 0.5 and gap ≤ 0.15, against the return drop / against |Δa|.",
        "",
        "| method / score | ρ seed means | ρ agents | gap | ρ with \\|Δa\\| | gap with \\|Δa\\| | AOPC return − random | AOPC \\|Δa\\| − random | meets |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    yes = {True: "yes", False: "no"}
    for key, m in s["methods"].items():
        md.append(
            f"| {key} | {_rank(m['rank'])} | {_cell(m['rho_agents'])} | {_gap(m['gap'])} "
            f"| {_rank(m['rank_action'])} | {_gap(m['gap_action'])} | {_excess(m['excess'])} "
            f"| {_excess(m['action_excess'], 3)} | {yes[meets_target(m)]} / {yes[meets_target(m, 'action')]} |"
        )
    md.append("")
    return md

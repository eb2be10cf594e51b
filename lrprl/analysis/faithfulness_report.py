"""Test-time faithfulness across agents (seeds): the summary, its report section and figures.

Per reference: each entity's return drop when the agents see it at the reference (the mean over
agents of each agent's paired mean drop, Student-t 95 % CI over agents; how many agents' own
episode CI lies above 0), the action change; per attribution method and score: Spearman's ρ of
its importance with the drop (mean over agents [CI], and on the seed means), the deletion
curves' AOPC and its excess over random orders (mean over agents [CI]).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lrprl.analysis.figures import _label, heatmap_figure, plt, save
from lrprl.analysis.stats import mean_ci, rank_correlation

PAPER = "lrp_epsilon/signed"  # the paper's explanation: LRP-ε (≈ LRP-0), signed importance


def _ci(values, bounds=(-np.inf, np.inf)) -> dict:
    """Mean and Student-t 95 % CI over agents, the CI clipped to ``bounds`` (a correlation's ±1)."""
    m, lo, hi = mean_ci([v for v in values if v is not None and not np.isnan(v)])
    return {"mean": m, "ci_low": float(np.clip(lo, *bounds)), "ci_high": float(np.clip(hi, *bounds))}


def summarise(per_run: list[dict]) -> dict:
    """The cross-agent summary of :func:`lrprl.faithfulness.agent_faithfulness` results."""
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
        methods = {}
        for key in runs[0]["deletion"]["aopc"]:
            method, score = key.split("/")
            imp = np.array([run["importance"][method][score] for run in runs])
            random_mean = [float(np.mean(run["deletion"]["random_aopc"])) for run in runs]
            methods[key] = {
                "importance": imp.mean(0).tolist(),
                "rho_return": _ci(
                    [run["agreement"]["return_drop"][key]["spearman"] for run in runs], (-1, 1)
                ),
                "rho_action": _ci(
                    [run["agreement"]["action_change"][key]["spearman"] for run in runs], (-1, 1)
                ),
                "rho_seed_mean": rank_correlation(imp.mean(0), drops.mean(0), n_resamples=500),
                "aopc": _ci([run["deletion"]["aopc"][key] for run in runs]),
                "excess": _ci([run["deletion"]["aopc"][key] - m for run, m in zip(runs, random_mean)]),
                "action_aopc": _ci([run["deletion"]["action_aopc"][key] for run in runs]),
                "action_excess": _ci(
                    [
                        run["deletion"]["action_aopc"][key] - np.mean(run["deletion"]["random_action_aopc"])
                        for run in runs
                    ]
                ),
                "curve": np.mean([run["deletion"]["curves"][key] for run in runs], 0).tolist(),
            }
        randoms = np.array([run["deletion"]["random_curves"] for run in runs])  # [agents, R, C+1]
        out["references"][ref] = {
            "single": single,
            "sensitivity": np.mean([run["action_change"]["matrix"] for run in runs], 0).tolist(),
            "methods": methods,
            "random_aopc": _ci([float(np.mean(run["deletion"]["random_aopc"])) for run in runs]),
            "random_action_aopc": _ci(
                [float(np.mean(run["deletion"]["random_action_aopc"])) for run in runs]
            ),
            "random_curve": randoms.mean((0, 1)).tolist(),
            "random_band": [randoms.mean(0).min(0).tolist(), randoms.mean(0).max(0).tolist()],
        }
    return out


def _f(x, digits=2) -> str:
    return "—" if x is None or (isinstance(x, float) and np.isnan(x)) else f"{x:.{digits}f}"


def _cell(c: dict, digits=2) -> str:
    return f"{_f(c['mean'], digits)} [{_f(c['ci_low'], digits)}, {_f(c['ci_high'], digits)}]"


def figures(summary: dict, out: Path, title: str) -> dict[str, str]:
    """Per reference: the drops beside LRP's importance and the deletion curves
    (``faithfulness_<ref>.png``), and the action sensitivity matrix (``sensitivity_<ref>.png``)."""
    entities, actions, names = summary["entities"], summary["actions"], {}
    for ref, s in summary["references"].items():
        names[ref] = f"faithfulness_{ref}.png"
        faithfulness_figure(
            s, entities, f"{title}: test-time faithfulness ({ref} reference)", out / names[ref]
        )
        sens = np.array(s["sensitivity"])
        heat = sens / np.clip(sens.max(-1, keepdims=True), 1e-300, None)
        heatmap_figure(heat, actions, entities, out / f"sensitivity_{ref}.png",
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
            b.plot(k, m["curve"], marker=".", color=f"C{i % 10}", label=key)
    b.set_xlabel("entities replaced (most important first)")
    b.set_ylabel("mean return")
    b.set_title("deletion curves")
    b.legend(fontsize=6, ncol=2)
    fig.suptitle(title)
    return save(fig, path)


def section(summary: dict, figures: dict[str, str]) -> list[str]:
    """The report.md section."""
    entities = summary["entities"]
    n = len(summary["agents"])
    md = [
        "## Test-time faithfulness (the explained agents perturbed)",
        "",
        f"{n} agent(s) × {summary['episodes']} paired episodes (the same seeds, so the same goals, in every "
        "condition). An entity is replaced by a reference value in what the agent sees (the world is "
        "unchanged): `zero` (what LRP-0 measures against) or `mean` (its mean over the agent's own "
        "states). Drop: unperturbed return − perturbed return, mean over agents [95 % CI over agents]; "
        "'agents' counts those whose own paired-episode CI lies above 0. |Δa|: the mean norm of the "
        "deterministic action's change on the unperturbed states.",
        "",
    ]
    for ref, s in summary["references"].items():
        md += [f"### Reference: {ref}", "", f"![faithfulness]({figures[ref]})", ""]
        md += ["| entity | return drop [CI] | agents | |Δa| | LRP-ε importance |", "|---|---|---|---|---|"]
        paper = s["methods"].get(PAPER, {}).get("importance")
        for c, e in enumerate(entities):
            row = s["single"][e]
            imp = _f(paper[c]) if paper else "—"
            md.append(
                f"| {e} | {_cell(row)} | {row['agents_dropping']}/{n} | {_f(row['action_change'], 3)} | {imp} |"
            )
        md += [
            "",
            "Methods: Spearman's ρ of each method's entity importance with the return drop (mean over agents, "
            "and on the seed means) and with |Δa|; deletion (entities replaced cumulatively, most important "
            "first): AOPC of the return and of |Δa| on the agent's own states, each beside random orders "
            f"(return: {_cell(s['random_aopc'])}; |Δa|: {_cell(s['random_action_aopc'], 3)}).",
            "",
            "| method / score | ρ with the drop (agents) | ρ seed means [CI] | ρ with |Δa| | AOPC return [CI] | − random [CI] | AOPC |Δa| − random [CI] |",
            "|---|---|---|---|---|---|---|",
        ]
        for key, m in s["methods"].items():
            r = m["rho_seed_mean"]
            md.append(
                f"| {key} | {_cell(m['rho_return'])} | {_f(r['spearman'])} [{_f(r['ci_low'])}, {_f(r['ci_high'])}] "
                f"| {_cell(m['rho_action'])} | {_cell(m['aopc'])} | {_cell(m['excess'])} | {_cell(m['action_excess'], 3)} |"
            )
        md.append("")
    return md

"""The fault-adaptation report (paper §1, §5): break a joint of a trained robot, let it adapt,
and read what the explanation says changed.

An adaptation sweep holds, per broken joint j and seed k, an *adapted* run (``init_from``: the
standard agent of seed k, trained on under ``block:j``) and a *scratch* run (the same fault,
trained from nothing). From their ``result.json`` files, per joint:

* performance ``p_before`` (the source run's final performance, healthy robot), ``p_fault`` (the
  source policy on the broken robot, before any training: the adapted run's frame-0 evaluation),
  ``p_adapted`` (its final performance), ``p_scratch``;
* recovery ratio of the seed means ``(p̄_adapted − p̄_fault) / (p̄_before − p̄_fault)`` — 0: no
  recovery, 1: back to healthy — with a percentile-bootstrap 95 % CI over seeds (seeds resampled
  with their three numbers); the ratio of the means, so it agrees in sign with the table's means
  (a mean of per-seed ratios explodes where a seed's fault cost nothing; those seeds are named);
  immediate drop ``d_k = (p_before − p_fault) / |p_before|``;
* adapted vs scratch: Welch's test, adjusted over the broken joints as one family;
* substitution: each entity's (joint's) LRP importance right after the fault (frame 0, the old
  policy) against after adaptation (the last evaluation), paired t-test over seeds, adjusted over
  every joint × entity as one family; below 3 seeds no test;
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

import numpy as np
from scipy import stats as sps

from lrprl.analysis import stats


def _per_seed(runs: list[dict]) -> dict[int, dict]:
    return {r["seed"]: r for r in runs if r["status"] == "done"}


def recovery(before: float, fault: float, adapted: float) -> float:
    """``(p_adapted − p_fault) / (p_before − p_fault)``; NaN when the fault cost nothing."""
    lost = before - fault
    return (adapted - fault) / lost if lost > 1e-12 else math.nan


def recovery_of_means(before, fault, adapted, n_resamples: int = 2000, seed: int = 0) -> dict:
    """:func:`recovery` of the seed means, with a percentile-bootstrap CI over seeds (module
    docstring); ``free``: the seeds' indices whose fault cost nothing (p_fault ≥ p_before)."""
    b, f, a = (np.asarray(v, float) for v in (before, fault, adapted))
    out = {"mean": recovery(b.mean(), f.mean(), a.mean()) if b.size else math.nan, "ci_low": math.nan,
           "ci_high": math.nan, "n": int(b.size), "per_seed": [recovery(*x) for x in zip(b, f, a)],
           "free": [int(i) for i in np.nonzero(b - f <= 1e-12)[0]]}  # fmt: skip
    if b.size < stats.MIN_N or math.isnan(out["mean"]):
        return out

    def ratio(bb, ff, aa, axis=-1):
        lost = bb.mean(axis) - ff.mean(axis)
        return np.where(
            lost > 1e-12, (aa.mean(axis) - ff.mean(axis)) / np.where(lost > 1e-12, lost, 1.0), np.nan
        )

    boot = sps.bootstrap((b, f, a), ratio, paired=True, vectorized=True, n_resamples=n_resamples,
                         method="percentile", random_state=np.random.default_rng(seed))  # fmt: skip
    out.update(ci_low=float(boot.confidence_interval.low), ci_high=float(boot.confidence_interval.high))
    return out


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
            float(sps.ttest_rel(after[:, c], before[:, c]).pvalue) if len(pairs) >= stats.MIN_N else math.nan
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
    before, fault, final, drops = [], [], [], []
    for r in adapted.values():
        source = r["init_from"] or {}
        if not r["evals"] or r["evals"][0]["frame"] != 0 or source.get("final_performance") is None:
            continue
        b, f, a = source["final_performance"], r["evals"][0]["return"], r["final_performance"]
        before.append(b), fault.append(f), final.append(a)
        drops.append((b - f) / abs(b) if b else math.nan)
    scratch_final = [r["final_performance"] for r in scratch.values()]
    out = {
        name: _mean_ci(v)
        for name, v in (("before", before), ("fault", fault), ("adapted", final), ("scratch", scratch_final))
    }
    out["recovery"] = recovery_of_means(before, fault, final)
    out["drop"] = _mean_ci([x for x in drops if not math.isnan(x)])
    out["adapted_vs_scratch_p"] = stats.welch_p(final, scratch_final)
    out["seeds"] = sorted(adapted)
    for key in ("entity_importance", "joint_importance"):
        out[key] = _importance_change(adapted, key)
        out[key + "_curve"] = _curve(adapted, key)
    return out


def _mean_ci(values) -> dict:
    return stats.mean_ci_fields(values) | {"n": len(values), "values": list(values)}


def summarise(
    rows: list[dict], relevance: dict | None = None, correction: str = "holm", alpha: float = stats.ALPHA
) -> dict:
    """Per broken joint: :func:`summarise_joint`, its p-values adjusted per family (module
    docstring); plus the fault-faithfulness score."""
    blocked = [r for r in rows if r.get("kind") == "block"]
    joints = _ordered({r["target"] for r in blocked}, rows)
    per_joint = {
        j: summarise_joint(
            [r for r in blocked if r["target"] == j and r.get("init_from")],
            [r for r in blocked if r["target"] == j and not r.get("init_from")],
        )
        for j in joints
    }
    _adjust(per_joint, correction)
    return {
        "joints": per_joint,
        "correction": correction,
        "alpha": alpha,
        "faithfulness": _fault_faithfulness(per_joint, rows, relevance),
    }


def _adjust(per_joint: dict, correction: str) -> None:
    """Adjusted p-values beside the raw ones: adapted vs scratch over the joints, and each
    importance kind's substitution tests over every joint × entity."""
    joints = list(per_joint)
    p = stats.adjust([per_joint[j]["adapted_vs_scratch_p"] for j in joints], correction)
    for j, adjusted in zip(joints, p):
        per_joint[j]["adapted_vs_scratch_p_adjusted"] = float(adjusted)
    for key in ("entity_importance", "joint_importance"):
        tested = [j for j in joints if per_joint[j][key] is not None]
        if not tested:
            continue
        family = stats.adjust([per_joint[j][key]["p"] for j in tested], correction)
        for j, row in zip(tested, family):
            per_joint[j][key]["p_adjusted"] = row.tolist()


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

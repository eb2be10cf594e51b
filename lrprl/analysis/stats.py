"""Statistics of the evaluation phase (scipy).

* final performance of a run: mean eval return of its last K evaluations (``result.json``);
* per setting: mean over seeds with a Student-t 95 % confidence interval;
* normalised performance ``1 + (p − p_standard) / |p_standard|`` — ``p / p_standard`` for
  positive returns, and for negative returns (FetchReach) still 1 = as good as the standard
  setting, smaller = worse; linear, so confidence intervals map over; drop ``= 1 − normalised``;
* pairwise significance: Welch's t-test on per-seed final performances (default), or the
  authors' Student's t-test between the seed-averaged evaluation curves (``method="student_curves"``);
* multiple comparisons: every family of p-values adjusted together (:func:`adjust`: Holm's
  step-down by default, Benjamini–Hochberg as an option); a test with fewer than
  :data:`MIN_N` seeds in a group gives no p-value ("n too small");
* effect size: Hedges' g of a setting against standard, ``g = J · (m₁ − m₀) / s_pooled`` with
  ``J = 1 − 3 / (4 (n₀ + n₁) − 9)``, and a normal 95 % CI from
  ``Var(g) = (n₀ + n₁) / (n₀ n₁) + g² / (2 (n₀ + n₁ − 3.94))`` (Hedges & Olkin);
* planning: the seeds per group at which Welch's two-sided test at level α detects the observed
  difference with 80 % power (:func:`seeds_needed`, noncentral t);
* faithfulness: Spearman's ρ (and Kendall's τ) between LRP importance and performance drop over
  the ablated entities/joints, with a paired percentile-bootstrap confidence interval and a
  permutation p-value (exact where the pairings can be enumerated); magnitude faithfulness, the
  mean gap between the normalised importance and the normalised drop (:func:`magnitude_gap`),
  and an order's AOPC among random orders' (:func:`lrprl.analysis.resampling.order_p`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from scipy import stats

from lrprl.analysis.resampling import pairings_p, pearson_along, spearman_ci

METHODS = ("welch", "student_curves")
CORRECTIONS = ("holm", "bh", "none")
MIN_N = 3  # seeds per group below which a test gives no p-value
ALPHA = 0.05


def spearman(x, y) -> float:
    """Spearman's ρ (scipy), NaN where either side is constant."""
    if np.ptp(x) == 0 or np.ptp(y) == 0:
        return math.nan
    return float(stats.spearmanr(x, y).statistic)


def mean_ci_fields(values: Sequence[float], bounds=(-math.inf, math.inf)) -> dict:
    """:func:`mean_ci` as ``{"mean", "ci_low", "ci_high"}``, the interval clipped to ``bounds``
    (a correlation's ±1)."""
    m, lo, hi = mean_ci(values)
    return {"mean": m, "ci_low": float(np.clip(lo, *bounds)), "ci_high": float(np.clip(hi, *bounds))}


def mean_ci(values: Sequence[float], level: float = 0.95) -> tuple[float, float, float]:
    """``(mean, low, high)``; the interval is NaN with fewer than 2 values."""
    x = np.asarray(values, dtype=float)
    if x.size == 0:
        return math.nan, math.nan, math.nan
    m = float(x.mean())
    if x.size < 2:
        return m, math.nan, math.nan
    if np.ptp(x) == 0:  # no spread: the interval is the point (scipy would warn and give NaN)
        return m, m, m
    low, high = stats.t.interval(level, x.size - 1, loc=m, scale=stats.sem(x))
    return m, float(low), float(high)


def normalised(value: float, standard: float) -> float:
    """``1 + (p − p_std) / |p_std|``: 1 = as good as the standard setting, < 1 = worse (any sign)."""
    if standard == 0 or math.isnan(standard) or math.isnan(value):
        return math.nan
    return 1.0 + (value - standard) / abs(standard)


def welch_p(a: Sequence[float], b: Sequence[float]) -> float:
    """Welch's two-sided t-test; NaN below :data:`MIN_N` values in either group."""
    if len(a) < MIN_N or len(b) < MIN_N:
        return math.nan
    return float(stats.ttest_ind(a, b, equal_var=False).pvalue)


def adjust(p, method: str = "holm") -> np.ndarray:
    """Family-wise adjusted p-values of ``p`` (any shape; NaNs are not tests and stay NaN):
    ``holm`` — ``p̃_(i) = max_{j ≤ i} min(1, (m − j + 1) p_(j))`` over the m sorted p-values;
    ``bh`` — Benjamini–Hochberg (scipy's ``false_discovery_control``); ``none``."""
    if method not in CORRECTIONS:
        raise ValueError(f"unknown correction {method!r}; valid: {', '.join(CORRECTIONS)}")
    p = np.asarray(p, dtype=float)
    out = p.copy()
    ok = ~np.isnan(p)
    if method == "none" or not ok.any():
        return out
    x = p[ok]
    if method == "bh":
        out[ok] = stats.false_discovery_control(x, method="bh")
        return out
    order = np.argsort(x, kind="stable")
    m = x.size
    stepped = np.maximum.accumulate(np.minimum(1.0, (m - np.arange(m)) * x[order]))
    adjusted = np.empty(m)
    adjusted[order] = stepped
    out[ok] = adjusted
    return out


def hedges_g(
    treated: Sequence[float], control: Sequence[float], level: float = 0.95
) -> tuple[float, float, float]:
    """``(g, low, high)`` of ``treated`` against ``control`` (module docstring); NaN below
    :data:`MIN_N` values in either group or without spread."""
    a, b = np.asarray(treated, float), np.asarray(control, float)
    n1, n0 = a.size, b.size
    if n1 < MIN_N or n0 < MIN_N:
        return math.nan, math.nan, math.nan
    pooled = math.sqrt(((n1 - 1) * a.var(ddof=1) + (n0 - 1) * b.var(ddof=1)) / (n1 + n0 - 2))
    if pooled == 0:
        return math.nan, math.nan, math.nan
    g = (1 - 3 / (4 * (n1 + n0) - 9)) * (a.mean() - b.mean()) / pooled
    half = stats.norm.ppf(0.5 + level / 2) * math.sqrt((n1 + n0) / (n1 * n0) + g**2 / (2 * (n1 + n0 - 3.94)))
    return float(g), float(g - half), float(g + half)


def welch_power(n: int, diff: float, sd_a: float, sd_b: float, alpha: float = ALPHA) -> float:
    """Power of Welch's two-sided test with ``n`` per group for a true difference ``diff``
    (noncentral t, Welch–Satterthwaite degrees of freedom)."""
    se2 = (sd_a**2 + sd_b**2) / n
    df = se2**2 / ((sd_a**2 / n) ** 2 / (n - 1) + (sd_b**2 / n) ** 2 / (n - 1))
    crit, ncp = stats.t.ppf(1 - alpha / 2, df), abs(diff) / math.sqrt(se2)
    return float(stats.nct.sf(crit, df, ncp) + stats.nct.cdf(-crit, df, ncp))


def seeds_needed(
    a: Sequence[float], b: Sequence[float], alpha: float = ALPHA, power: float = 0.8, most: int = 10_000
):
    """The smallest n per group with which Welch's test at ``alpha`` detects the observed
    difference of means (the observed SDs taken as true) with ``power``; None below
    :data:`MIN_N` seeds, without spread or difference, or past ``most``."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    if a.size < MIN_N or b.size < MIN_N:
        return None
    diff, sd_a, sd_b = a.mean() - b.mean(), a.std(ddof=1), b.std(ddof=1)
    if diff == 0 or sd_a + sd_b == 0:
        return None
    low, high = 2, 2
    while welch_power(high, diff, sd_a, sd_b, alpha) < power:
        if high >= most:
            return None
        low, high = high, min(2 * high, most)
    while low < high:  # power grows with n: the first n that reaches it
        mid = (low + high) // 2
        low, high = (mid + 1, high) if welch_power(mid, diff, sd_a, sd_b, alpha) < power else (low, mid)
    return int(high)


def student_curves_p(curve_a: Sequence[float], curve_b: Sequence[float]) -> float:
    """The authors' test: Student's t-test between two seed-averaged evaluation curves."""
    n = min(len(curve_a), len(curve_b))
    if n < 2:
        return math.nan
    return float(stats.ttest_ind(curve_a[:n], curve_b[:n], equal_var=True).pvalue)


def p_matrix(groups: dict[str, dict], method: str = "welch") -> np.ndarray:
    """Pairwise p-values between settings; ``groups[name]`` has ``finals`` and ``curve``; NaN
    where either setting has fewer than :data:`MIN_N` seeds, whichever the test."""
    if method not in METHODS:
        raise ValueError(f"unknown test {method!r}; valid: {', '.join(METHODS)}")
    names = list(groups)
    p = np.full((len(names), len(names)), np.nan)
    for i, a in enumerate(names):
        for j, b in enumerate(names):
            if i == j or min(len(groups[a]["finals"]), len(groups[b]["finals"])) < MIN_N:
                continue  # (n too small: no test)
            if method == "welch":
                p[i, j] = welch_p(groups[a]["finals"], groups[b]["finals"])
            else:
                p[i, j] = student_curves_p(groups[a]["curve"], groups[b]["curve"])
    return p


def rank_correlation(importance, drop, n_resamples: int = 2000, seed: int = 0, level: float = 0.95) -> dict:
    """Spearman's ρ with a paired bootstrap CI, and Kendall's τ, between importance and drop."""
    x, y = np.asarray(importance, float), np.asarray(drop, float)
    ok = ~(np.isnan(x) | np.isnan(y))
    x, y = x[ok], y[ok]
    out = {
        "n": int(x.size),
        "spearman": math.nan,
        "spearman_p": math.nan,
        "ci_low": math.nan,
        "ci_high": math.nan,
        "kendall": math.nan,
        "kendall_p": math.nan,
        "spearman_permutation_p": math.nan,
    }
    if x.size < 3 or np.ptp(x) == 0 or np.ptp(y) == 0:
        return out
    rho = stats.spearmanr(x, y)
    tau = stats.kendalltau(x, y)
    out.update(
        spearman=float(rho.statistic),
        spearman_p=float(rho.pvalue),
        kendall=float(tau.statistic),
        kendall_p=float(tau.pvalue),
    )

    out["ci_low"], out["ci_high"] = spearman_ci(x, y, n_resamples, seed, level)
    rx, ry = stats.rankdata(x), stats.rankdata(y)  # (a permuted y ranks as its ranks permuted: ranked once)
    out["spearman_permutation_p"] = pairings_p(  # y's order permuted against x
        ry, lambda b, axis=-1: pearson_along(np.broadcast_to(rx, b.shape), b, axis), "two-sided",
        np.random.default_rng(seed),
    )  # fmt: skip
    return out


def magnitude_gap(importance, drop, n_resamples: int = 2000, seed: int = 0, level: float = 0.95) -> dict:
    """Magnitude faithfulness: ``mean_c |I_c − D_c|`` between a max-normalised importance and the
    drop normalised by its largest value (drops below 0, improvements, count as 0), with a paired
    percentile-bootstrap CI over the items and a one-sided permutation p (the share of pairings
    of importances with drops whose gap is as small); ``n_resamples=0``: the gap alone."""
    x = np.asarray(importance, float)
    y = np.clip(np.asarray(drop, float), 0, None)
    out = {
        "n": int(x.size),
        "gap": math.nan,
        "ci_low": math.nan,
        "ci_high": math.nan,
        "permutation_p": math.nan,
    }
    if x.size < 2 or y.max() <= 0 or x.max() <= 0:
        return out
    x, y = x / x.max(), y / y.max()
    out["gap"] = float(np.abs(x - y).mean())
    if not n_resamples:  # the point value only
        return out
    rng = np.random.default_rng(seed)
    boot = stats.bootstrap((x, y), lambda a, b, axis=-1: np.abs(a - b).mean(axis), paired=True, vectorized=True,
                           n_resamples=n_resamples, confidence_level=level, method="percentile", random_state=rng)  # fmt: skip
    out["ci_low"], out["ci_high"] = float(boot.confidence_interval.low), float(boot.confidence_interval.high)
    out["permutation_p"] = pairings_p(y, lambda b, axis=-1: np.abs(np.broadcast_to(x, b.shape) - b).mean(axis), "less", rng)  # fmt: skip
    return out


def kind_tests(settings: dict, method: str, correction: str, alpha: float = ALPHA) -> dict:
    """One ablation kind's tests (its settings, standard first): the pairwise p-matrix, raw and
    adjusted as one family (its upper triangle); each setting against standard, raw and adjusted
    as another, with Hedges' g and the seeds needed, written into ``settings``."""
    names, standard = list(settings), settings["standard"]["finals"]
    p = p_matrix(settings, method)
    upper = np.triu(np.ones_like(p, dtype=bool), 1)
    pairwise = np.full_like(p, np.nan)
    pairwise[upper] = adjust(p[upper], correction)
    pairwise = np.where(upper, pairwise, pairwise.T)
    vs_standard = adjust(p[0, 1:], correction)
    for name, raw, adjusted in zip(names[1:], p[0, 1:], vs_standard):
        finals = settings[name]["finals"]
        g, lo, hi = hedges_g(finals, standard)
        settings[name].update(
            p=float(raw), p_adjusted=float(adjusted), hedges_g=g, hedges_g_ci=[lo, hi],
            seeds_needed=seeds_needed(finals, standard, alpha),
        )  # fmt: skip
    return {"settings": names, "p": p.tolist(), "p_adjusted": pairwise.tolist(), "correction": correction}

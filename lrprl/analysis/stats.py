"""Statistics of the evaluation phase (scipy).

* final performance of a run: mean eval return of its last K evaluations (``result.json``);
* per setting: mean over seeds with a Student-t 95 % confidence interval;
* normalised performance ``1 + (p − p_standard) / |p_standard|`` — ``p / p_standard`` for
  positive returns, and for negative returns (FetchReach) still 1 = as good as the standard
  setting, smaller = worse; linear, so confidence intervals map over; drop ``= 1 − normalised``;
* pairwise significance: Welch's t-test on per-seed final performances (default), or the
  authors' Student's t-test between the seed-averaged evaluation curves (``method="student_curves"``);
* faithfulness: Spearman's ρ (and Kendall's τ) between LRP importance and performance drop over
  the ablated entities/joints, with a paired percentile-bootstrap confidence interval.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence

import numpy as np
from scipy import stats

METHODS = ("welch", "student_curves")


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
    if len(a) < 2 or len(b) < 2:
        return math.nan
    return float(stats.ttest_ind(a, b, equal_var=False).pvalue)


def student_curves_p(curve_a: Sequence[float], curve_b: Sequence[float]) -> float:
    """The authors' test: Student's t-test between two seed-averaged evaluation curves."""
    n = min(len(curve_a), len(curve_b))
    if n < 2:
        return math.nan
    return float(stats.ttest_ind(curve_a[:n], curve_b[:n], equal_var=True).pvalue)


def p_matrix(groups: dict[str, dict], method: str = "welch") -> np.ndarray:
    """Pairwise p-values between settings; ``groups[name]`` has ``finals`` and ``curve``."""
    if method not in METHODS:
        raise ValueError(f"unknown test {method!r}; valid: {', '.join(METHODS)}")
    names = list(groups)
    p = np.full((len(names), len(names)), np.nan)
    for i, a in enumerate(names):
        for j, b in enumerate(names):
            if i == j:
                continue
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

    def statistic(a, b):
        with warnings.catch_warnings():  # a resample may repeat one pair: ρ undefined, count as 0
            warnings.simplefilter("ignore")
            r = stats.spearmanr(a, b).statistic
        return 0.0 if np.isnan(r) else r

    boot = stats.bootstrap(
        (x, y),
        statistic,
        paired=True,
        vectorized=False,
        n_resamples=n_resamples,
        confidence_level=level,
        method="percentile",
        random_state=np.random.default_rng(seed),
    )
    out.update(ci_low=float(boot.confidence_interval.low), ci_high=float(boot.confidence_interval.high))
    return out

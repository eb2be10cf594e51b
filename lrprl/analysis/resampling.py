"""Resampling tests of the statistics (scipy): the exact permutation test over every pairing
where they can be enumerated, an order's statistic among random orders', and the paired
percentile-bootstrap CI of Spearman's ρ (vectorised along an axis)."""

from __future__ import annotations

import functools
import itertools
import math

import numpy as np
from scipy import stats

PAIRINGS_RESAMPLES = 50_000  # every pairing up to n = 8 (8! = 40 320): the exact test


def pairings_p(y, statistic, alternative: str, rng, n_resamples: int = PAIRINGS_RESAMPLES) -> float:
    """The p-value of ``scipy.stats.permutation_test((y,), statistic, permutation_type="pairings",
    vectorized=True, n_resamples=n_resamples, alternative=alternative, random_state=rng)``.

    Where the ``n!`` pairings can be enumerated (``n! ≤ n_resamples``) the test is exact and this
    is its null distribution, ``statistic(y[π])`` over every permutation ``π`` (one cached table:
    scipy builds it from Python tuples at every call, ~50 ms at n = 8), and scipy's p: the share of
    the null at or below (``less``) / above (``greater``) the observed statistic within scipy's
    100-eps tolerance for ties; ``two-sided`` twice the smaller, at most 1. Otherwise scipy's own
    random pairings (tests/test_stats.py holds both to scipy)."""
    n = y.shape[-1]
    if math.factorial(n) > n_resamples:
        return float(stats.permutation_test((y,), statistic, permutation_type="pairings", vectorized=True,
                                            n_resamples=n_resamples, alternative=alternative, random_state=rng).pvalue)  # fmt: skip
    observed, null = np.asarray(statistic(y, axis=-1)), statistic(y[_every_pairing(n)], axis=-1)
    gamma = np.abs(np.finfo(observed.dtype).eps * 100 * observed)
    less = np.count_nonzero(null <= observed + gamma) / null.size
    greater = np.count_nonzero(null >= observed - gamma) / null.size
    return float(
        min({"less": less, "greater": greater, "two-sided": 2 * min(less, greater)}[alternative], 1.0)
    )


@functools.cache
def _every_pairing(n: int) -> np.ndarray:
    """Every permutation of ``range(n)``, one per row (``[n!, n]``, itertools' order)."""
    table = np.array(list(itertools.permutations(range(n))), dtype=np.intp)
    table.flags.writeable = False
    return table


def order_p(value: float, random_values) -> float:
    """One-sided permutation p of an order's statistic (an AOPC) among random orders':
    ``(1 + #{random ≥ value}) / (1 + R)``."""
    r = np.asarray(random_values, float)
    return float((1 + np.sum(r >= value)) / (1 + r.size)) if r.size else math.nan


def spearman_ci(x, y, n_resamples: int, seed: int, level: float) -> tuple[float, float]:
    """Paired percentile-bootstrap CI of Spearman's ρ (a resample that repeats one pair has no ρ:
    it counts as 0)."""

    def statistic(a, b, axis=-1):
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.nan_to_num(spearman_along(a, b, axis), nan=0.0)

    boot = stats.bootstrap((x, y), statistic, paired=True, vectorized=True, n_resamples=n_resamples,
                           confidence_level=level, method="percentile", random_state=np.random.default_rng(seed))  # fmt: skip
    return float(boot.confidence_interval.low), float(boot.confidence_interval.high)


def spearman_along(a, b, axis=-1):
    """Spearman's ρ along ``axis``: Pearson's r of the ranks."""
    return pearson_along(stats.rankdata(a, axis=axis), stats.rankdata(b, axis=axis), axis)


def pearson_along(ra, rb, axis=-1):
    """Pearson's r along ``axis``."""
    ra = ra - ra.mean(axis=axis, keepdims=True)
    rb = rb - rb.mean(axis=axis, keepdims=True)
    return (ra * rb).sum(axis) / np.sqrt((ra**2).sum(axis) * (rb**2).sum(axis))

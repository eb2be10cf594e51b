"""The report's statistics against scipy and hand computations on known data."""

import math

import numpy as np
import pytest
from scipy import stats as sps

from lrprl.analysis import resampling, stats

pytestmark = pytest.mark.fast


def test_mean_ci_is_the_student_t_interval():
    x = [1.0, 2.0, 4.0, 7.0]
    m, lo, hi = stats.mean_ci(x)
    half = sps.t.ppf(0.975, 3) * np.std(x, ddof=1) / math.sqrt(4)
    assert m == pytest.approx(3.5) and lo == pytest.approx(3.5 - half) and hi == pytest.approx(3.5 + half)
    assert math.isnan(stats.mean_ci([2.0])[1]) and math.isnan(stats.mean_ci([])[0])


def test_welch_p_by_hand():
    a, b = [10.1, 9.8, 10.4, 10.0, 9.9], [8.0, 9.5, 7.1, 8.8]
    va, vb = np.var(a, ddof=1) / len(a), np.var(b, ddof=1) / len(b)
    t = (np.mean(a) - np.mean(b)) / math.sqrt(va + vb)
    dof = (va + vb) ** 2 / (va**2 / (len(a) - 1) + vb**2 / (len(b) - 1))
    assert stats.welch_p(a, b) == pytest.approx(2 * sps.t.sf(abs(t), dof))
    assert math.isnan(stats.welch_p([1.0], b))


def test_student_curves_and_p_matrix():
    groups = {
        "standard": {"finals": [1, 2, 3], "curve": [0, 1, 2, 3]},
        "x": {"finals": [5, 6, 7], "curve": [1, 2, 3, 4, 9]},
    }
    p = stats.p_matrix(groups, "student_curves")
    assert p[0, 1] == pytest.approx(sps.ttest_ind([0, 1, 2, 3], [1, 2, 3, 4]).pvalue) and math.isnan(p[0, 0])
    w = stats.p_matrix(groups, "welch")
    assert w[1, 0] == w[0, 1] == pytest.approx(sps.ttest_ind([1, 2, 3], [5, 6, 7], equal_var=False).pvalue)
    with pytest.raises(ValueError, match="welch"):
        stats.p_matrix(groups, "anova")


def test_normalised_means_one_is_as_good_for_any_sign():
    assert stats.normalised(50.0, 100.0) == 0.5  # p / p_standard for positive returns
    assert stats.normalised(-15.0, -10.0) == 0.5  # 50 % more cost: half a standard worse
    assert stats.normalised(-5.0, -10.0) == 1.5
    assert math.isnan(stats.normalised(1.0, 0.0))


def test_rank_correlation_matches_scipy_and_has_a_bootstrap_interval():
    imp = [1.0, 0.3, 0.2, 0.25, 0.05, 0.1, 0.4]
    drop = [0.9, 0.2, 0.25, 0.3, 0.0, 0.05, 0.35]
    out = stats.rank_correlation(imp, drop, n_resamples=500)
    assert out["spearman"] == pytest.approx(sps.spearmanr(imp, drop).statistic)
    assert out["kendall"] == pytest.approx(sps.kendalltau(imp, drop).statistic)
    assert out["ci_low"] <= out["spearman"] <= out["ci_high"] and out["n"] == 7
    assert stats.rank_correlation(imp, drop, n_resamples=500) == out  # seeded
    assert math.isnan(stats.rank_correlation([1, 2], [2, 1])["spearman"])  # too few items


def test_holm_and_bh_agree_with_statsmodels_and_nans_are_not_tests():
    from statsmodels.stats.multitest import multipletests

    rng = np.random.default_rng(0)
    for m in (1, 2, 5, 15):
        p = rng.uniform(0, 0.2, m)
        for ours, theirs in (("holm", "holm"), ("bh", "fdr_bh")):
            np.testing.assert_allclose(stats.adjust(p, ours), multipletests(p, method=theirs)[1], rtol=1e-12)
    matrix = np.array([[np.nan, 0.01, 0.04], [0.01, np.nan, 0.03], [0.04, 0.03, np.nan]])
    adjusted = stats.adjust(matrix, "holm")
    assert np.isnan(np.diag(adjusted)).all()
    np.testing.assert_allclose(
        adjusted[~np.isnan(matrix)], multipletests(matrix[~np.isnan(matrix)], method="holm")[1]
    )
    np.testing.assert_array_equal(stats.adjust([0.2, np.nan], "none"), [0.2, np.nan])
    with pytest.raises(ValueError, match="valid: holm, bh, none"):
        stats.adjust([0.1], "bonferonni")


def test_hedges_g_and_its_interval_agree_with_statsmodels():
    from statsmodels.stats.meta_analysis import effectsize_smd

    a, b = [-3.1, -2.5, -4.0, -3.3, -2.9], [-6.0, -5.2, -7.1, -6.4]
    g, lo, hi = stats.hedges_g(a, b)
    smd, var = effectsize_smd(np.mean(a), np.std(a, ddof=1), 5, np.mean(b), np.std(b, ddof=1), 4)
    assert g == pytest.approx(smd, rel=1e-9)
    half = sps.norm.ppf(0.975) * math.sqrt(var)
    assert (lo, hi) == (pytest.approx(smd - half, rel=1e-6), pytest.approx(smd + half, rel=1e-6))
    assert math.isnan(stats.hedges_g([1.0, 2.0], b)[0])  # n too small


def test_seeds_needed_reaches_the_power_a_simulation_of_welchs_test_finds():
    a, b = [-3.0, -2.0, -4.5, -3.5], [-4.0, -5.5, -3.9, -5.0]
    n = stats.seeds_needed(a, b)
    assert n is not None and n > 2
    rng = np.random.default_rng(1)
    mu, sd = (np.mean(a), np.mean(b)), (np.std(a, ddof=1), np.std(b, ddof=1))

    def simulated_power(k, trials=4000):
        x = rng.normal(mu[0], sd[0], (trials, k))
        y = rng.normal(mu[1], sd[1], (trials, k))
        return (sps.ttest_ind(x, y, axis=1, equal_var=False).pvalue <= 0.05).mean()

    assert simulated_power(n) >= 0.78 and simulated_power(n - 1) < 0.82
    assert stats.seeds_needed(a, a) is None and stats.seeds_needed(a[:2], b) is None


def test_the_permutation_p_of_spearman_is_the_exact_one():
    import itertools

    x, y = [0.1, 0.5, 0.3, 0.9, 0.7, 0.2], [0.0, 0.6, 0.1, 0.8, 0.9, 0.4]
    rho = sps.spearmanr(x, y).statistic
    perms = [sps.spearmanr(x, list(p)).statistic for p in itertools.permutations(y)]
    exact = np.mean([abs(r) >= abs(rho) - 1e-12 for r in perms])
    assert stats.rank_correlation(x, y)["spearman_permutation_p"] == pytest.approx(exact, abs=1e-9)


def test_magnitude_gap_by_hand_and_its_exact_permutation_p():
    """Normalised importance against the drop normalised by its largest (negative drops count 0);
    the one-sided p is the share of all 4! pairings whose gap is as small, enumerated here."""
    import itertools

    imp, drop = [1.0, 0.5, 0.25, 0.0], [4.0, 1.0, 2.0, -1.0]
    out = stats.magnitude_gap(imp, drop, n_resamples=500)
    y = np.array([1.0, 0.25, 0.5, 0.0])
    assert out["gap"] == pytest.approx(np.abs(np.array(imp) - y).mean())
    gaps = [np.abs(np.array(imp) - y[list(p)]).mean() for p in itertools.permutations(range(4))]
    assert out["permutation_p"] == pytest.approx(np.mean(np.array(gaps) <= out["gap"] + 1e-12))
    assert out["ci_low"] <= out["gap"] <= out["ci_high"]
    assert stats.magnitude_gap(imp, drop, n_resamples=500) == out  # seeded
    assert math.isnan(stats.magnitude_gap([1, 0], [-1, -2])["gap"])  # no drop to normalise by


@pytest.mark.parametrize("n", [3, 5, 8, 9])
def test_the_pairings_p_is_scipys_permutation_test(n):
    """lrprl's exact pairings test (every permutation from one cached table) gives scipy's p to the
    bit, ties and every alternative included; past n! > 50 000 (n = 9) it is scipy's random test."""
    rng = np.random.default_rng(n)
    x = rng.random(n)
    spearman = lambda b, axis=-1: resampling.spearman_along(np.broadcast_to(x, b.shape), b, axis)  # noqa: E731
    gap = lambda b, axis=-1: np.abs(np.broadcast_to(x, b.shape) - b).mean(axis)  # noqa: E731
    for y in (
        rng.random(n),
        np.round(rng.random(n), 1),
        x[::-1].copy(),
        x.copy(),
    ):  # ties; -1 and +1 extremes
        for statistic in (spearman, gap):
            for alternative in ("less", "greater", "two-sided"):
                scipy_p = sps.permutation_test((y,), statistic, permutation_type="pairings", vectorized=True,
                                               n_resamples=50_000, alternative=alternative,
                                               random_state=np.random.default_rng(1)).pvalue  # fmt: skip
                ours = resampling.pairings_p(y, statistic, alternative, np.random.default_rng(1))
                assert ours == float(scipy_p), (y, alternative)


def test_order_p_counts_the_random_orders_as_good():
    assert resampling.order_p(3.0, [1, 2, 3, 4]) == pytest.approx(3 / 5)
    assert resampling.order_p(9.0, [1, 2]) == pytest.approx(1 / 3)
    assert math.isnan(resampling.order_p(1.0, []))

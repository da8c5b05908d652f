"""pddpg_jax.stats: its point estimates are rliable's, its "95%" intervals cover the truth 93-97% of the
time at the seed counts the paper's grid uses (normal and skewed draws), and its tests keep their level.

Coverage is measured on many vectorised draws, so that the Monte-Carlo error (sd sqrt(0.95 * 0.05 / draws))
is well under the 2 points allowed: 20,000 draws (0.15 points) for means, 6,000 (0.28) for P(X > Y)."""
import itertools

import numpy as np
import pytest
from scipy.stats import norm

from pddpg_jax import stats


def mc_allowance(rate: float, draws: int) -> float:
    """Three Monte-Carlo sds of a rate measured on `draws` draws: how far above `rate` a valid test's
    observed rejection rate may land by chance (one time in 700)."""
    return 3 * np.sqrt(rate * (1 - rate) / draws)


def t_coverage(x, truth):
    e = stats.t_interval(x.mean(-1), [(x, 1.0)])
    return float(np.mean((e.low <= truth) & (truth <= e.high)))


FAILING = (lambda rng, s: np.where(rng.random(s) < 0.2, rng.normal(0.0, 1.0, s), rng.normal(3.0, 1.0, s)), 2.4)


@pytest.mark.parametrize("n", [5, 10])
def test_the_mean_interval_covers_the_truth_on_normal_draws(n):
    """Here 94.8% (n=5) and 95.0% (n=10); with the normal quantile for t's (a planted bug) 88% at n=5,
    and the old expanded-percentile bootstrap covered 92-93%."""
    x = np.random.default_rng(n).normal(3.0, 2.0, (20000, n))
    assert abs(t_coverage(x, 3.0) - 0.95) <= 0.02


def test_the_mean_interval_covers_the_truth_on_skewed_draws():
    """Returns of which 20% fail (N(0, 1) instead of N(3, 1)), 10 seeds: 93.6% here; the old
    expanded-percentile bootstrap covers 93.0% on such draws and scipy's BCa 91.7% (400 draws each).
    (At 5 seeds the t interval covers 93.3% on these, the old bootstrap 91.2%, and t 91.9% on
    lognormal(0, 0.5) draws: no interval built from 5 runs can see a failure none of them had.)"""
    draw, truth = FAILING
    x = draw(np.random.default_rng(7), (20000, 10))
    assert abs(t_coverage(x, truth) - 0.95) <= 0.02


def test_the_mean_difference_interval_covers_the_truth():
    """Welch: unequal spreads and one side skewed, 10 v 10."""
    rng = np.random.default_rng(8)
    draw, truth = FAILING
    x, y = draw(rng, (20000, 10)), rng.normal(1.0, 2.0, (20000, 10))
    e = stats.t_interval(x.mean(-1) - y.mean(-1), [(x, 1.0), (y, -1.0)])
    assert abs(np.mean((e.low <= truth - 1.0) & (truth - 1.0 <= e.high)) - 0.95) <= 0.02


SHARED_SHAPES = {"lognormal": lambda rng, s: rng.lognormal(0.0, 1.0, s),
                 "bimodal": lambda rng, s: np.where(rng.random(s) < 0.2, rng.normal(0.0, 0.5, s), rng.normal(3.0, 0.5, s))}


@pytest.mark.parametrize("kind,n", [("lognormal", 5), ("lognormal", 10), ("bimodal", 5)])
def test_the_permutation_interval_of_a_difference_covers_where_welch_over_covers(kind, n):
    """Both sides drawn alike (the report's equivalence claims at no difference): the studentized
    permutation interval covers 95.2-95.6% here, where Welch's t covers 97.4-98.2% (printed before; planted
    as permutation_p, it fails all three)."""
    rng = np.random.default_rng(n)
    x, y = SHARED_SHAPES[kind](rng, (4000, n)), SHARED_SHAPES[kind](rng, (4000, n))
    covered = np.concatenate([stats.permutation_p(x[i:i + 500], y[i:i + 500], 0.0) > 0.05 for i in range(0, 4000, 500)])
    assert abs(covered.mean() - 0.95) <= 0.015, covered.mean()


def test_the_permutation_interval_is_the_set_of_shifts_its_test_accepts():
    """Its ends bracket exactly the shifts not rejected (checked at the truth on 60 draws, and just inside and
    outside each end); no interval from one run a side or without spread."""
    rng = np.random.default_rng(3)
    for _ in range(60):
        x, y = rng.lognormal(0.0, 1.0, 10), rng.lognormal(0.0, 1.0, 10)
        e = stats.permutation_interval(x, y)
        assert e.low < x.mean() - y.mean() < e.high
        assert (e.low <= 0.0 <= e.high) == (stats.permutation_p(x, y, 0.0) > 0.05)
        width = e.high - e.low
        for end, inward in ((e.low, 1.0), (e.high, -1.0)):
            assert stats.permutation_p(x, y, end + inward * 1e-3 * width) > 0.05
            assert stats.permutation_p(x, y, end - inward * 1e-3 * width) <= 0.05
    assert stats.permutation_interval(np.ones(1), np.ones(3)).fmt() == "0.00 [n/a (1 seed a side)]"
    assert stats.permutation_interval(np.ones(4), np.ones(4)).fmt() == "0.00 [n/a (no spread)]"
    assert stats.permutation_interval(np.arange(3.0), np.arange(3.0)).fmt() == "0.00 [n/a (3 v 3 runs: too few)]"


@pytest.mark.parametrize("n,m", [(5, 5), (10, 10), (5, 10)])
def test_the_probability_of_improvement_interval_covers_the_truth_and_is_never_zero_wide(n, m):
    """X ~ N(d, 1), Y ~ N(0, 1): P(X > Y) = Phi(d / sqrt(2)), at truths from 0.5 to 0.96 (rank-based,
    so any monotone skew of both sides gives the same coverage). Here 94-96.3%; the old bootstrap
    covered 80% at 0.86 and 44% at 0.96 (printing [1.00, 1.00] on 56% of those draws); Hanley-McNeil's variance unscaled (a planted
    bug) covers 90.7% at 0.5 at 5 v 5."""
    rng = np.random.default_rng(n * 100 + m)
    variance = stats._hanley_mcneil(stats.THETAS, n, m)
    for truth in (0.5, 0.64, 0.76, 0.86, 0.96):
        x = rng.normal(np.sqrt(2) * norm.ppf(truth), 1, (6000, n))
        y = rng.normal(0, 1, (6000, m))
        low, high = stats.score_interval(stats._improvement(x, y), variance)
        assert (high > low).all(), truth
        assert abs(np.mean((low <= truth) & (truth <= high)) - 0.95) <= 0.02, truth
    e = stats.probability_of_improvement(np.arange(n) + 100.0, np.arange(m, dtype=float))
    assert e.value == 1.0 and e.low < 0.9 and e.high == 1.0


def test_mann_whitney_is_exact():
    """Its p-value is the share of all 252 ways to split the 10 runs 5 / 5 whose U is at least the
    observed one (no normal approximation)."""
    x, y = np.array([3.1, 2.2, 5.0, 4.4, 0.3]), np.array([1.0, 0.1, 2.0, -1.0, 0.5])
    both = np.concatenate([x, y])
    u = lambda a, b: (a[:, None] > b[None, :]).sum()
    observed = u(x, y)
    splits = [u(both[list(i)], np.delete(both, list(i))) for i in itertools.combinations(range(10), 5)]
    greater, less = stats.mann_whitney(x, y)
    assert greater == pytest.approx(np.mean(np.array(splits) >= observed))
    assert less == pytest.approx(np.mean(np.array(splits) <= observed))


def test_holm_keeps_the_family_and_matches_its_definition():
    p = np.array([0.01, 0.04, 0.03, 0.005])
    np.testing.assert_allclose(stats.holm(p), [0.03, 0.06, 0.06, 0.02])  # sorted: 4x, 3x, 2x, 1x, made monotone
    null = np.random.default_rng(9).random((20000, 9))  # 9 true nulls
    assert np.mean((stats.holm(null) < 0.05).any(-1)) <= 0.05 + mc_allowance(0.05, 20000)


def test_at_least_keeps_its_level_when_all_but_the_claimed_number_are_false():
    """'At least 8 of 10': 7 hypotheses plainly false (p near 0), 3 true (uniform p): the claim is
    false and must be held at most 5% of the time. Fisher on all ten p-values (a planted bug) holds it
    on every draw."""
    rng = np.random.default_rng(10)
    p = np.concatenate([rng.random((20000, 7)) * 1e-6, rng.random((20000, 3))], -1)
    assert np.mean(stats.at_least(p, 8) < 0.05) <= 0.05 + mc_allowance(0.05, 20000)
    assert np.mean(stats.at_least(p, 7) < 0.05) > 0.99  # 7 are false: found


def test_t_test_above_keeps_its_level_at_the_margin():
    x = np.random.default_rng(11).normal(0.1, 0.3, (20000, 10))
    above, below = stats.t_test_above(x, 0.1)
    assert np.mean(above < 0.05) <= 0.05 + mc_allowance(0.05, 20000)
    assert np.mean(below < 0.05) <= 0.05 + mc_allowance(0.05, 20000)


def test_point_estimates_are_rliables():
    from rliable import metrics
    rng = np.random.default_rng(1)
    x, y = rng.normal(size=(10, 3)), rng.normal(0.3, 1, size=(10, 3))  # (runs, tasks)
    assert stats.iqm(x).value == pytest.approx(float(metrics.aggregate_iqm(x)))
    assert stats.mean(x).value == pytest.approx(float(metrics.aggregate_mean(x)))
    assert stats.probability_of_improvement(x, y).value == pytest.approx(float(metrics.probability_of_improvement(x, y)))


def test_too_few_runs_give_no_interval_and_nans_are_dropped():
    e = stats.mean(np.array([1.0, np.nan]))
    assert e.value == 1.0 and (e.low, e.high) == (-np.inf, np.inf)
    assert (stats.mean([2.0, 2.0, 2.0]).low, stats.mean([2.0, 2.0, 2.0]).high) == (-np.inf, np.inf)  # no spread
    mean, low, high = stats.band(np.ones((1, 4)))
    assert (mean == low).all() and (mean == high).all()


def test_the_band_is_the_mean_curve_within_its_interval():
    curves = np.random.default_rng(2).normal(size=(10, 50)) + np.arange(50)
    mean, low, high = stats.band(curves, reps=500)
    np.testing.assert_allclose(mean, curves.mean(0))
    assert (low < mean).all() and (mean < high).all()


FAR_FAILING = (lambda rng, s: np.where(rng.random(s) < 0.2, rng.normal(0.0, 0.5, s), rng.normal(3.0, 0.5, s)))


def mixture_median(p_fail=0.2):
    from scipy.optimize import brentq
    return brentq(lambda m: p_fail * norm.cdf(m, 0, 0.5) + (1 - p_fail) * norm.cdf(m, 3, 0.5) - 0.5, -5, 10)


@pytest.mark.parametrize("n", [6, 10])
def test_the_median_interval_covers_on_normal_skewed_and_bimodal_returns(n):
    """The median's interpolated order-statistic interval covers the true median 95% +- 1.5 points on
    normal, lognormal(0, 1) and bimodal returns (20% of seeds failing far from the rest: N(0, 0.5) among
    N(3, 0.5)); here 94.6-95.4%. On those bimodal returns the mean's t interval covers 89% at n=10 (and
    a 5-seed range 93.8% whatever the returns). Without the interpolation (a planted bug: the widest
    pair at or above 95%) it covers 97.9% at n=10."""
    rng = np.random.default_rng(40 + n)
    for draw, truth in ((lambda s: rng.normal(3.0, 2.0, s), 3.0), (lambda s: rng.lognormal(0.0, 1.0, s), 1.0),
                        (lambda s: FAR_FAILING(rng, s), mixture_median())):
        x = np.sort(draw((20000, n)), -1)
        low, high, note = stats.median_interval(x)
        assert note == "" and abs(np.mean((low <= truth) & (truth <= high)) - 0.95) <= 0.015, truth


def test_the_mean_t_interval_misses_on_far_failures_where_the_median_covers():
    """Why the reports give medians: 10 seeds, 20% failing far from the rest, the t interval of the
    mean covers 89% (outside 95 +- 1.5), the median's 94.8%."""
    x = FAR_FAILING(np.random.default_rng(77), (20000, 10))
    assert t_coverage(x, 0.2 * 0.0 + 0.8 * 3.0) < 0.92
    low, high, _ = stats.median_interval(np.sort(x, -1))
    assert abs(np.mean((low <= mixture_median()) & (mixture_median() <= high)) - 0.95) <= 0.015


def test_an_interval_that_cannot_be_computed_says_why():
    assert stats.mean([1.0]).fmt() == "1.00 [n/a (1 seed)]"
    assert str(stats.mean([2.0, 2.0, 2.0])) == "2.0 [n/a (no spread)]"
    assert stats.probability_of_improvement([1.0], [0.0]).fmt() == "1.00 [n/a (1 seed a side)]"
    assert stats.mean_difference([], [1.0]).fmt() == "n/a (no runs)"
    assert str(stats.median([1.0, 2.0, 3.0, 4.0, 5.0])) == "3.0 [1.0, 5.0] (the range: 93.8% coverage)"


def test_at_least_holds_when_exactly_u_are_false():
    """'At least 8 of 10' with exactly 8 false, each at a permutation test's floor (1 / 2,001), the other
    2 true (uniform p), at Holm's first step of a family of 15 (0.05 / 15): held on every draw. Fisher's
    combination alone (a planted bug) sums the 2 true ones' p-values into its statistic and holds it on
    about a third."""
    rng = np.random.default_rng(12)
    p = np.concatenate([np.full((20000, 8), 1 / 2001), rng.random((20000, 2))], -1)
    assert np.mean(stats.at_least(p, 8) < 0.05 / 15) > 0.99


def test_the_welch_test_keeps_its_level_at_the_shift():
    rng = np.random.default_rng(13)
    x, y = rng.normal(0.1, 0.3, (20000, 10)), rng.normal(0.0, 0.6, (20000, 6))
    above, below = stats.welch_test(x, y, 0.1)
    for p in (above, below):
        assert abs(np.mean(p < 0.05) - 0.05) <= mc_allowance(0.05, 20000)


def iqm_truth(draw):
    from scipy.stats import trim_mean
    return trim_mean(draw(np.random.default_rng(501), 400000), 0.25)


IQM_DRAWS = {"normal": lambda rng, s: rng.normal(3.0, 2.0, s), "lognormal": lambda rng, s: rng.lognormal(0.0, 1.0, s),
             "bimodal": FAR_FAILING}


@pytest.mark.parametrize("n", [5, 10])
def test_the_iqm_interval_covers_on_normal_skewed_and_bimodal_returns(n):
    """The IQM's interval (its bootstrap percentiles widened by a factor calibrated per n on normal runs,
    as the reports print it) covers the population's IQM 95% +- 1.5 points on normal, lognormal(0, 1) and
    bimodal returns, 1,500 draws each (Monte-Carlo sd 0.6); here 94.3-95.1%. Hesterberg's expansion of the percentiles (a
    planted bug, the interval before) covered 93.1% at 5 runs (the replicates stay inside the runs'
    range) and 96.1-96.8% at 10."""
    for kind, draw in IQM_DRAWS.items():
        truth = iqm_truth(draw)
        x = draw(np.random.default_rng(60 + n), (1500, n))
        e = stats.iqm_interval([x])
        assert abs(np.mean((e.low <= truth) & (truth <= e.high)) - 0.95) <= 0.015, (kind, n)

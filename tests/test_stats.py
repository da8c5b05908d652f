"""pddpg_jax.stats: its point estimates are rliable's, and its "95%" intervals cover the truth about
95% of the time at the seed counts the paper's grid uses."""
import numpy as np
import pytest
from scipy.stats import norm

from pddpg_jax import stats


def coverage(draw, truth, estimate, trials=600):
    rng = np.random.default_rng(0)
    hits = [(e.low <= truth <= e.high) for e in (estimate(*draw(rng), seed=i) for i in range(trials))]
    return float(np.mean(hits))


@pytest.mark.parametrize("n", [5, 10])
def test_the_mean_interval_covers_the_truth(n):
    """Here 92% (n=5) and 93% (n=10); a plain percentile bootstrap covers 85% and 89% on these draws."""
    c = coverage(lambda rng: (rng.normal(3.0, 2.0, n),), 3.0, lambda x, seed: stats.mean(x, seed=seed))
    assert 0.9 <= c <= 0.99, c


def test_the_probability_of_improvement_interval_covers_the_truth():
    """X ~ N(0.5, 1), Y ~ N(0, 1): P(X > Y) = Phi(0.5 / sqrt(2)), 10 runs a side."""
    truth = float(norm.cdf(0.5 / np.sqrt(2)))
    c = coverage(lambda rng: (rng.normal(0.5, 1, 10), rng.normal(0, 1, 10)), truth,
                 lambda x, y, seed: stats.probability_of_improvement(x, y, seed=seed))
    assert 0.9 <= c <= 0.99, c


def test_the_mean_difference_interval_covers_the_truth():
    c = coverage(lambda rng: (rng.normal(1.0, 1, 5), rng.normal(0, 2, 5)), 1.0,
                 lambda x, y, seed: stats.mean_difference(x, y, seed=seed))
    assert 0.9 <= c <= 0.99, c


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
    mean, low, high = stats.band(np.ones((1, 4)))
    assert (mean == low).all() and (mean == high).all()


def test_the_band_is_the_mean_curve_within_its_interval():
    curves = np.random.default_rng(2).normal(size=(10, 50)) + np.arange(50)
    mean, low, high = stats.band(curves, reps=500)
    np.testing.assert_allclose(mean, curves.mean(0))
    assert (low < mean).all() and (mean < high).all()

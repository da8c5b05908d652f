"""Statistics over seeds, in the manner of rliable (Agarwal et al., 2021): means, interquartile means,
mean differences and the probability of improvement, each with a 95% stratified-bootstrap interval.

Scores are one array of run scores (one task), a list of such arrays (one per task: a stratum each,
lengths may differ) or a (runs, tasks) matrix. A stratified bootstrap resamples the runs of each task
(and, for two-sample statistics, of each side) independently, with replacement.

Intervals are *expanded* percentile intervals (Hesterberg, "What teachers should know about the
bootstrap", 2015, section 5): the plain percentile interval of a mean covers too rarely at a few runs
(83% for a "95%" interval at 5 runs, 90% at 10), because the bootstrap spreads sqrt((n-1)/n) as wide
as the sampling distribution and ignores that the spread itself is estimated. The expanded interval
takes the bootstrap percentiles at the level where a normal interval would be as wide as Student's
t interval with n-1 degrees of freedom, stretched by sqrt(n/(n-1)); n is the smallest stratum, so the
correction errs on the wide side. It tends to the plain percentile interval as n grows. Fewer than
2 runs in any stratum give no interval (low = -inf, high = +inf), which reads as "unclear".

Vectorised numpy (all replications at once), so a report of many claims takes seconds; the point
estimates equal rliable's (tests/test_stats.py checks them).
"""
from __future__ import annotations

from typing import Callable, NamedTuple, Sequence

import numpy as np

REPS = 2000  # bootstrap replications
LEVEL = 0.95


class Estimate(NamedTuple):
    value: float
    low: float     # the 95% confidence interval
    high: float

    def __str__(self) -> str:
        return f"{self.value:.1f} [{self.low:.1f}, {self.high:.1f}]"

    def fmt(self, digits: int = 2) -> str:
        return f"{self.value:.{digits}f} [{self.low:.{digits}f}, {self.high:.{digits}f}]"


def strata(scores) -> list[np.ndarray]:
    """One float array of run scores per task, NaNs (runs without a score) dropped."""
    if isinstance(scores, np.ndarray) and scores.ndim == 2:
        columns = list(scores.T)
    elif isinstance(scores, (list, tuple)) and scores and np.ndim(scores[0]) == 1:
        columns = list(scores)
    else:
        columns = [scores]
    columns = [np.asarray(c, np.float64).ravel() for c in columns]
    return [c[np.isfinite(c)] for c in columns]


def expanded_level(n: int, level: float = LEVEL) -> float:
    """The coverage to read bootstrap percentiles at, for `level` at n runs (Hesterberg's expansion)."""
    from scipy import stats as st
    if n < 2:
        return float("nan")
    z = np.sqrt(n / (n - 1)) * st.t.ppf(0.5 + level / 2, n - 1)
    return float(1 - 2 * st.norm.sf(z))


def bootstrap(samples: Sequence[np.ndarray], statistic: Callable, reps: int = REPS, seed: int = 0,
              level: float = LEVEL) -> Estimate:
    """statistic(samples) and its expanded-percentile interval over a stratified bootstrap.

    `statistic` takes a list of arrays, stratum by stratum, whose last axis holds the runs, and
    reduces that axis: it is called once on the data and once on all `reps` resamples at a time
    (arrays of shape (reps, n_stratum))."""
    samples = [np.asarray(s, np.float64) for s in samples]
    value = float(statistic(samples))
    n = min(len(s) for s in samples)
    if n < 2:
        return Estimate(value, -np.inf, np.inf)
    rng = np.random.default_rng(seed)
    resampled = [s[rng.integers(0, len(s), size=(reps, len(s)))] for s in samples]
    replicates = np.asarray(statistic(resampled), np.float64)
    tail = (1 - expanded_level(n, level)) / 2
    low, high = np.quantile(replicates, [tail, 1 - tail])
    return Estimate(value, float(low), float(high))


def _mean_of_tasks(samples):
    return np.mean([s.mean(-1) for s in samples], axis=0)


def _iqm(samples):
    from scipy.stats import trim_mean
    return trim_mean(np.concatenate(samples, axis=-1), 0.25, axis=-1)


def _improvement(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """P(X > Y) + P(X = Y) / 2 over all pairs of runs (the Mann-Whitney U statistic over n m)."""
    a, b = x[..., :, None], y[..., None, :]
    return ((a > b) + 0.5 * (a == b)).mean((-1, -2))


def mean(scores, reps: int = REPS, seed: int = 0) -> Estimate:
    """The mean score (of each task's mean, over tasks)."""
    return bootstrap(strata(scores), _mean_of_tasks, reps, seed)


def iqm(scores, reps: int = REPS, seed: int = 0) -> Estimate:
    """Interquartile mean (the mean of the middle 50% of all runs): robust to one outlying seed."""
    return bootstrap(strata(scores), _iqm, reps, seed)


def _two_sample(x, y):
    xs, ys = strata(x), strata(y)
    if len(xs) != len(ys):
        raise ValueError(f"x has {len(xs)} tasks and y {len(ys)}")
    return xs + ys, len(xs)


def mean_difference(x, y, reps: int = REPS, seed: int = 0) -> Estimate:
    """mean(X) - mean(Y): each task's difference of means, averaged over tasks."""
    samples, k = _two_sample(x, y)
    return bootstrap(samples, lambda s: _mean_of_tasks(s[:k]) - _mean_of_tasks(s[k:]), reps, seed)


def probability_of_improvement(x, y, reps: int = REPS, seed: int = 0) -> Estimate:
    """P(a run of X scores higher than a run of Y), averaged over tasks (0.5: no difference)."""
    samples, k = _two_sample(x, y)
    return bootstrap(samples, lambda s: np.mean([_improvement(a, b) for a, b in zip(s[:k], s[k:])], axis=0),
                     reps, seed)


def band(curves, reps: int = REPS, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(mean, low, high) over runs at each point of `curves` (runs, points): the mean curve and its
    pointwise expanded-percentile band (runs resampled as a whole, so one resample is one set of curves)."""
    curves = np.asarray(curves, np.float64)
    value = curves.mean(0)
    n = len(curves)
    if n < 2:
        return value, value, value
    idx = np.random.default_rng(seed).integers(0, n, size=(reps, n))
    counts = np.zeros((reps, n))
    np.add.at(counts, (np.arange(reps)[:, None], idx), 1.0)  # how often each run is drawn
    replicates = counts @ curves / n  # (reps, points), without a (reps, runs, points) array
    tail = (1 - expanded_level(n)) / 2
    low, high = np.quantile(replicates, [tail, 1 - tail], axis=0)
    return value, low, high

"""Statistics over seeds, as rliable (Agarwal et al., 2021) computes them: means and interquartile
means with 95% stratified-bootstrap confidence intervals, and the probability of improvement.

Scores are arrays of shape (runs,) for one task or (runs, tasks) for several; each entry is one
run's (seed's) score. `band` gives a curve's mean over runs with a 95% bootstrap band per point.
rliable is an optional dependency (`pip install 'pddpg_jax[paper]'`).
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

REPS = 2000  # bootstrap replications (rliable's default of 50,000 buys little at a few seeds)
REPS_IMPROVEMENT = 500  # each replication runs a Mann-Whitney U test: 2,000 take ~12 s on a CPU


class Estimate(NamedTuple):
    value: float
    low: float     # 95% confidence interval
    high: float

    def __str__(self) -> str:
        return f"{self.value:.1f} [{self.low:.1f}, {self.high:.1f}]"


def _rliable():
    import warnings
    warnings.filterwarnings("ignore", "random_state is deprecated", FutureWarning)  # arch, called by rliable
    try:
        from rliable import library, metrics
    except ImportError:
        raise ImportError("the statistics need rliable: pip install 'pddpg_jax[paper]' (or pip install rliable)") from None
    return library, metrics


def _as_matrix(scores) -> np.ndarray:
    scores = np.asarray(scores, np.float64)
    return scores[:, None] if scores.ndim == 1 else scores


def _interval(scores, func, seed: int) -> Estimate:
    library, _ = _rliable()
    point, interval = library.get_interval_estimates({"x": _as_matrix(scores)}, lambda x: np.array([func(x)]),
                                                     reps=REPS, random_state=np.random.RandomState(seed))
    return Estimate(float(point["x"][0]), float(interval["x"][0, 0]), float(interval["x"][1, 0]))


def mean(scores, seed: int = 0) -> Estimate:
    return _interval(scores, np.mean, seed)


def iqm(scores, seed: int = 0) -> Estimate:
    """Interquartile mean (the mean of the middle 50% of runs): robust to one outlying seed."""
    _, metrics = _rliable()
    return _interval(scores, metrics.aggregate_iqm, seed)


def probability_of_improvement(x, y, seed: int = 0) -> Estimate:
    """P(a run of X scores higher than a run of Y), averaged over tasks, with its 95% interval."""
    library, metrics = _rliable()
    point, interval = library.get_interval_estimates(
        {"xy": [_as_matrix(x), _as_matrix(y)]}, lambda a, b: np.array([metrics.probability_of_improvement(a, b)]),
        reps=REPS_IMPROVEMENT, random_state=np.random.RandomState(seed))
    return Estimate(float(point["xy"][0]), float(interval["xy"][0, 0]), float(interval["xy"][1, 0]))


def band(curves, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(mean, low, high) over runs at each point of `curves` (runs, points): a stratified
    bootstrap of the mean, each point its own stratum."""
    library, _ = _rliable()
    curves = np.asarray(curves, np.float64)
    point, interval = library.get_interval_estimates({"c": curves}, lambda x: np.mean(x, axis=0), reps=REPS,
                                                     random_state=np.random.RandomState(seed))
    return point["c"], interval["c"][0], interval["c"][1]

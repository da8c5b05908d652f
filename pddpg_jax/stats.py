"""Statistics over seeds, in the manner of rliable (Agarwal et al., 2021): means, interquartile means,
mean differences and the probability of improvement, each with a 95% interval, and the tests the
paper report's verdicts come from.

Scores are one array of run scores (one task), a list of such arrays (one per task: a stratum each,
lengths may differ) or a (runs, tasks) matrix.

Intervals. Means and mean differences: t intervals (Welch-Satterthwaite degrees of freedom): they
cover 95% on normal returns, not on skewed or bimodal ones (82-89% on lognormal(0, 1) returns, or 20% of
seeds failing far from the rest, at 5-10 seeds: experiments/results/report_calibration.md), and no
interval of a mean from 10 seeds can cover on the bimodal ones (11% of such draws hold no failing
seed). So no report prints a mean's t interval as a score's. Mean differences (paper_report, beside its
equivalence claims): the shifts a studentized permutation test does not reject (permutation_interval),
exact where both sides share a shape, 94.9-95.3% on the three at 5-10 seeds (Welch's t: 97-98% on the
skewed and bimodal ones), 93.0-94.2% where one side spreads 3x the other (Welch: 94.7-95.0%). Medians: an
interpolated order-statistic interval (median()), 94.8-95.2% on all three at 6 and 10 seeds (5 seeds:
the range, 93.8% whatever the returns), what the reports give as a score (summary.md, the laptop
study, dmc_report, bench_peers). P(X > Y): a score interval (Newcombe 2006), never zero-width. IQM:
a stratified bootstrap (the runs of each task resampled independently, with replacement), its plain
95% percentile interval widened about the estimate by a factor calibrated per number of runs on normal
samples (iqm_interval, IQM_WIDENING): 94.0-96.0% on the three at 5, 6 and 10 seeds for one task,
93.8-95.7% over 10 tasks (where Hesterberg's expanded percentiles covered 92.6-96.8% for one task).
Curve bands: the bootstrap read at *expanded*
percentiles (Hesterberg, "What teachers should know about the bootstrap", 2015, section 5): the
plain percentile interval covers too rarely at a few runs, because the bootstrap spreads
sqrt((n-1)/n) as wide as the sampling distribution and ignores that the spread itself is estimated;
the expansion reads the percentiles where a normal interval would be as wide as Student's t
interval, n being the smallest stratum. Fewer than 2 runs in any stratum give no interval
(low = -inf, high = +inf), which reads as "unclear" and prints as "n/a (why)". tests/test_stats.py and
experiments/report_calibration.py measure the coverage.

Tests. One-sided exact Mann-Whitney rank tests, one-sided t and Welch tests, a two-sided studentized
permutation test of a difference of means, Holm's adjustment of a
family, and the partial-conjunction test of "at least u of n". The point estimates equal rliable's
(tests/test_stats.py checks them).
"""
from __future__ import annotations

import functools
import itertools
import math
from typing import Callable, NamedTuple, Sequence

import numpy as np

REPS = 2000  # bootstrap replications
LEVEL = 0.95


class Estimate(NamedTuple):
    value: float
    low: float     # the 95% confidence interval (-inf, inf: none could be computed)
    high: float
    why: str = ""  # why there is no interval ("1 seed", "no spread"), printed in its place

    def __str__(self) -> str:
        return self.fmt(1)

    def fmt(self, digits: int = 2) -> str:
        """'value [low, high]', or 'value [n/a (why)]' where no interval could be computed."""
        if not np.isfinite(self.value):
            return f"n/a ({self.why or 'no runs'})"
        if not (np.isfinite(self.low) and np.isfinite(self.high)):
            return f"{self.value:.{digits}f} [n/a ({self.why or 'too few runs'})]"
        note = f" ({self.why})" if self.why else ""
        return f"{self.value:.{digits}f} [{self.low:.{digits}f}, {self.high:.{digits}f}]{note}"


def _too_few(n: int) -> str:
    """Why a sample of n runs has no interval."""
    return "no runs" if n == 0 else f"{n} seed" if n == 1 else "no spread"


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
              level: float = LEVEL, read_at: Callable[[int, float], float] | None = None) -> Estimate:
    """statistic(samples) and its percentile interval over a stratified bootstrap, read at the coverage
    read_at(n, level) (default expanded_level; n: the smallest stratum).

    `statistic` takes a list of arrays, stratum by stratum, whose last axis holds the runs, and
    reduces that axis: it is called once on the data and once on all `reps` resamples at a time
    (arrays of shape (..., reps, n_stratum)). Leading axes of the samples (many draws at once, for
    calibration) broadcast; they share the resampled indices."""
    samples = [np.asarray(s, np.float64) for s in samples]
    value = np.asarray(statistic(samples), np.float64)[()]
    n = min(s.shape[-1] for s in samples)
    if n < 2:
        return Estimate(value, -np.inf, np.inf, _too_few(n))
    rng = np.random.default_rng(seed)
    resampled = [s[..., rng.integers(0, s.shape[-1], size=(reps, s.shape[-1]))] for s in samples]
    replicates = np.asarray(statistic(resampled), np.float64)
    tail = (1 - (read_at or expanded_level)(n, level)) / 2
    low, high = np.quantile(replicates, [tail, 1 - tail], axis=-1)
    return Estimate(value, low[()], high[()])


def _iqm(samples):
    from scipy.stats import trim_mean
    return trim_mean(np.concatenate(samples, axis=-1), 0.25, axis=-1)


def _improvement(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """P(X > Y) + P(X = Y) / 2 over all pairs of runs (the Mann-Whitney U statistic over n m)."""
    a, b = x[..., :, None], y[..., None, :]
    with np.errstate(invalid="ignore", divide="ignore"):  # counted, not averaged as floats: 3x faster
        return (np.count_nonzero(a > b, axis=(-1, -2)) + 0.5 * np.count_nonzero(a == b, axis=(-1, -2))) / (
            x.shape[-1] * y.shape[-1])


def mean(scores) -> Estimate:
    """The mean score (of each task's mean, over tasks), with its t interval (see t_interval): for normal
    returns only (82-89% on skewed or bimodal ones), so the reports give stats.median instead."""
    xs = strata(scores)
    return t_interval(float(np.mean([x.mean() for x in xs])) if all(len(x) for x in xs) else float("nan"),
                      [(x, 1.0 / len(xs)) for x in xs])


def iqm(scores, reps: int = REPS, seed: int = 0) -> Estimate:
    """Interquartile mean (the mean of the middle 50% of all runs): robust to one outlying seed."""
    return iqm_interval(strata(scores), reps, seed)


def iqm_interval(samples: Sequence[np.ndarray], reps: int = REPS, seed: int = 0) -> Estimate:
    """The IQM of strata `samples` (runs on the last axis; leading axes: many draws at once) with its
    interval: the stratified bootstrap's plain 95% percentile interval, widened about the estimate by
    iqm_widening (calibrated on normal runs, so that it covers 95% there). Reading the percentiles
    further out (Hesterberg's expansion, which suits a mean) covered 93% at 5 runs and 96-97% at 10: at
    5 runs the replicates of an IQM stay inside the runs' range, which holds the median on 93.75% of
    draws whatever they are, so only widening past the percentiles can reach 95%."""
    e = bootstrap(samples, _iqm, reps, seed, level=LEVEL, read_at=lambda n, level: level)
    f = iqm_widening(min(np.shape(s)[-1] for s in samples), len(samples))
    with np.errstate(invalid="ignore"):
        return Estimate(e.value, np.asarray(e.value - f * (e.value - e.low))[()],
                        np.asarray(e.value + f * (e.high - e.value))[()], e.why)


# The factor that widens the IQM's 95% percentile interval about the estimate so that it covers 95% of
# normal runs, {strata: {runs a stratum: factor}}: the 95th percentile over simulated normal samples of
# the factor each needs to reach the truth (calibrate_iqm_widening; 2,000 replications as the reports
# use, one stratum: 8,000 samples, 10 strata: 4,000; seed 100 strata + n). Irregular in n: scipy's
# trim_mean cuts int(n / 4) runs from each end, so a run more can mean a run more trimmed.
IQM_WIDENING = {1: {2: 12.589, 3: 2.794, 4: 1.617, 5: 1.32, 6: 1.271, 7: 1.189, 8: 1.097, 9: 1.094, 10: 1.064,
                    11: 1.098, 12: 1.069, 13: 1.062, 14: 1.068, 15: 1.04, 16: 1.059, 17: 1.04, 18: 1.035, 19: 1.021,
                    20: 1.051},
                10: {2: 1.644, 3: 1.274, 4: 1.169, 5: 1.131, 6: 1.091, 7: 1.085, 8: 1.097, 9: 1.047, 10: 1.049}}


def iqm_widening(n: int, strata_: int = 1) -> float:
    """IQM_WIDENING at n runs a stratum and `strata_` strata: beyond the table's runs its last entry
    (the factor shrinks towards 1 as n grows); between 1 and 10 strata linear in 1 / strata (not
    measured); more than 10 strata as 10."""
    if n < 2:
        return 1.0
    def at(table):
        return table.get(n, table[max(table)] if n > max(table) else 1.0)
    one, ten = at(IQM_WIDENING[1]), at(IQM_WIDENING[10])
    k = min(max(strata_, 1), 10)
    return float(ten + (one - ten) * (1 / k - 0.1) / 0.9)


def calibrate_iqm_widening(n: int, strata_: int = 1, draws: int = 8000, reps: int = REPS, seed: int = 0) -> float:
    """The factor for IQM_WIDENING: over `draws` samples of `strata_` N(0, 1) strata of n runs (truth 0),
    the 95th percentile of the factor by which each one's plain 95% percentile interval must widen
    about its estimate to reach the truth."""
    rng = np.random.default_rng(seed)
    need = []
    for start in range(0, draws, 200):
        xs = [rng.normal(size=(min(200, draws - start), n)) for _ in range(strata_)]
        e = bootstrap(xs, _iqm, reps, int(rng.integers(1 << 30)), read_at=lambda n_, level: level)
        with np.errstate(divide="ignore", invalid="ignore"):
            f = np.where(e.value > 0, e.value / (e.value - e.low), -e.value / (e.high - e.value))
        need.append(np.where(np.isfinite(f), f, np.inf))
    return float(np.quantile(np.concatenate(need), LEVEL))


def _two_sample(x, y):
    xs, ys = strata(x), strata(y)
    if len(xs) != len(ys):
        raise ValueError(f"x has {len(xs)} tasks and y {len(ys)}")
    return xs, ys


def mean_difference(x, y) -> Estimate:
    """mean(X) - mean(Y): each task's difference of means, averaged over tasks, with its Welch t interval."""
    xs, ys = _two_sample(x, y)
    k = len(xs)
    if not all(len(a) for a in xs + ys):
        return Estimate(float("nan"), -np.inf, np.inf, "no runs")
    value = float(np.mean([a.mean() - b.mean() for a, b in zip(xs, ys)]))
    return t_interval(value, [(a, 1.0 / k) for a in xs] + [(b, -1.0 / k) for b in ys])


def t_interval(value, parts, level: float = LEVEL) -> Estimate:
    """`value` = sum of weight * mean(sample) over `parts` ((sample, weight) pairs; samples' last
    axis holds the runs, leading axes broadcast), with its t interval: the standard error from each
    sample's variance, Welch-Satterthwaite's degrees of freedom. Not a bootstrap: a bootstrap's
    spread is sqrt((n-1)/n) of the sampling spread and its percentiles ignore that the spread is
    estimated. The t interval covers 95% on normal draws at any n, and 93% at 5-10 seeds on returns of
    which 20% fail (N(0, 1) among N(3, 1): tests/test_stats.py), where the expanded bootstrap covered
    91-93% and scipy's BCa 84-92%; with failures far from the rest (sd 0.5) none reaches 95% from 5-10
    runs (t 82% / 89%). A sample of fewer than 2 runs, or no spread at all, gives no interval (unclear)."""
    from scipy import stats as st
    value = np.asarray(value, np.float64)
    if any(np.shape(x)[-1] < 2 for x, _ in parts):
        return Estimate(value[()], -np.inf + 0 * value, np.inf + 0 * value,
                        _too_few(min(np.shape(x)[-1] for x, _ in parts)) + (" a side" if len(parts) > 1 else ""))
    v = np.stack([w * w * np.var(x, ddof=1, axis=-1) / np.shape(x)[-1] for x, w in parts])
    dof = np.array([np.shape(x)[-1] - 1 for x, _ in parts], np.float64).reshape((-1,) + (1,) * (v.ndim - 1))
    total = v.sum(0)
    with np.errstate(divide="ignore", invalid="ignore"):
        df = total ** 2 / np.sum(v ** 2 / dof, 0)
        half = np.where(total > 0, st.t.ppf(0.5 + level / 2, np.where(total > 0, df, 1.0)) * np.sqrt(total), np.inf)
    return Estimate(value[()], (value - half)[()], (value + half)[()], "" if value.ndim else
                    ("" if np.isfinite(half) else "no spread"))


SPLITS = 2000  # random splits of a permutation test where there are more than this many


@functools.lru_cache(maxsize=16)
def _splits(n: int, m: int, splits: int = SPLITS, seed: int = 0) -> np.ndarray:
    """Index arrays (splits, n + m) that deal n + m pooled runs into an X of n (first) and a Y of m:
    every split where there are at most `splits` of them (an exact test: 252 at 5 v 5), else the
    observed one first and `splits` - 1 random ones."""
    if math.comb(n + m, n) <= splits:
        out = [list(c) + [i for i in range(n + m) if i not in c] for c in itertools.combinations(range(n + m), n)]
        return np.asarray(out)  # the first is the observed split
    rng = np.random.default_rng(seed)
    return np.concatenate([np.arange(n + m)[None], rng.permuted(np.tile(np.arange(n + m), (splits - 1, 1)), axis=1)])


def _welch_t(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    vx, vy = x.var(ddof=1, axis=-1) / x.shape[-1], y.var(ddof=1, axis=-1) / y.shape[-1]
    with np.errstate(divide="ignore", invalid="ignore"):
        return (x.mean(-1) - y.mean(-1)) / np.sqrt(vx + vy)


def permutation_p(x, y, shift=0.0, splits: int = SPLITS) -> np.ndarray:
    """Two-sided p that mean(X) - mean(Y) = shift: a studentized permutation test (the Welch t of X - shift
    against Y, referred to its values over the splits of the pooled runs: Janssen 1997, Chung & Romano
    2013). Exact for any shape when both sides share it; with unequal spreads as valid as Welch's test
    as the runs grow. Last axis: runs; leading axes broadcast (shift's too). No spread: p = 1."""
    x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
    n, m = x.shape[-1], y.shape[-1]
    x = x - np.asarray(shift, np.float64)[..., None]
    shape = np.broadcast_shapes(x.shape[:-1], y.shape[:-1])
    pooled = np.concatenate([np.broadcast_to(x, shape + (n,)), np.broadcast_to(y, shape + (m,))], -1)
    dealt = pooled[..., _splits(n, m, splits)]  # (..., splits, n + m)
    t = np.abs(_welch_t(dealt[..., :n], dealt[..., n:]))
    observed = t[..., :1]
    with np.errstate(invalid="ignore"):
        p = np.mean(t >= observed * (1 - 1e-9), axis=-1)  # the observed split counts (p > 0)
    return np.where(np.isfinite(observed[..., 0]), p, 1.0)[()]


def permutation_interval(x, y, level: float = LEVEL, splits: int = SPLITS) -> Estimate:
    """mean(X) - mean(Y) with the shifts its studentized permutation test (permutation_p) does not reject at
    1 - level: 94.9-95.3% on normal, lognormal and bimodal returns at 5-10 seeds a side, where the Welch t
    interval covers 97-98% on the latter two, and 93.0-94.2% where one side spreads 3x the other
    (experiments/results/report_calibration.md). One sample of runs a side (1-D); fewer than 2 runs a side,
    no spread, or too few runs for any split to be rejected (3 v 3: 20 splits) give no interval."""
    x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
    value = float(x.mean() - y.mean()) if len(x) and len(y) else float("nan")
    welch = t_interval(value, [(x, 1.0), (y, -1.0)], level) if len(x) and len(y) else None
    if welch is None or not np.isfinite(welch.high):
        return welch or Estimate(value, -np.inf, np.inf, "no runs")
    alpha, step = 1 - level, welch.high - value

    def end(sign: float) -> float:  # the outermost shift not rejected: doubled out from Welch's end, then halved in
        inside, outside = 0.0, step
        while permutation_p(x, y, value + sign * outside, splits) > alpha:
            inside, outside = outside, 2 * outside
            if outside > 2 ** 40 * step:  # no shift is rejected: too few splits for this level
                return sign * np.inf
        for _ in range(30):
            middle = (inside + outside) / 2
            inside, outside = (middle, outside) if permutation_p(x, y, value + sign * middle, splits) > alpha else (inside, middle)
        return value + sign * inside

    low, high = end(-1.0), end(1.0)
    return Estimate(value, low, high, "" if np.isfinite(high - low) else f"{len(x)} v {len(y)} runs: too few")


def _hanley_mcneil(theta: np.ndarray, n: int, m: int) -> np.ndarray:
    """The variance of the U / (n m) estimate of P(X > Y) at truth theta (Hanley & McNeil 1982, with
    Newcombe's 2006 n* = (n + m) / 2 - 1), scaled so that at theta = 0.5 it is the exact null variance
    (n + m + 1) / (12 n m), which the exponential model understates (the scale fades towards 0 and 1)."""
    k = (n + m) / 2 - 1
    hm = lambda t: t * (1 - t) / (n * m) * (1 + (k - 1) * (1 - t) / (2 - t) + (k - 1) * t / (1 + t))
    c = (n + m + 1) / (12 * n * m) / hm(0.5)
    return hm(theta) * (1 + (c - 1) * 4 * theta * (1 - theta))


THETAS = np.linspace(0.0, 1.0, 4001)  # where the score interval of P(X > Y) is looked for


def probability_of_improvement(x, y, level: float = LEVEL) -> Estimate:
    """P(a run of X scores higher than a run of Y) (+ half the ties), averaged over tasks (0.5: no
    difference), with a score interval: the truths theta whose own variance puts the estimate within
    z standard errors (Newcombe 2006, method 5; tasks' variances add). Never zero-width: at 5 v 5 with
    every X above every Y it reads [0.65, 1.00], where the old expanded bootstrap read [1.00, 1.00]
    (zero-wide on 56% of draws at a truth of 0.96, covering 44%; 80% at 0.86). tests/test_stats.py
    checks this one's coverage: 94-96%."""
    xs, ys = _two_sample(x, y)
    if not all(len(a) for a in xs + ys):
        return Estimate(float("nan"), -np.inf, np.inf, "no runs")
    value = float(np.mean([_improvement(a, b) for a, b in zip(xs, ys)]))
    if min(len(a) for a in xs + ys) < 2:
        return Estimate(value, -np.inf, np.inf, "1 seed a side" if max(len(a) for a in xs + ys) < 2 else "1 seed on a side")
    variance = np.mean([_hanley_mcneil(THETAS, len(a), len(b)) for a, b in zip(xs, ys)], 0) / len(xs)
    low, high = score_interval(value, variance, level)
    return Estimate(value, float(low), float(high))


def score_interval(value, variance: np.ndarray, level: float = LEVEL) -> tuple[np.ndarray, np.ndarray]:
    """The truths theta in THETAS with (value - theta)^2 <= z^2 variance(theta): variance holds the
    estimate's variance at each of THETAS; value's leading axes broadcast (many draws at once)."""
    from scipy import stats as st
    z = st.norm.ppf(0.5 + level / 2)
    value = np.asarray(value, np.float64)
    distinct, where = np.unique(value, return_inverse=True)  # U / (n m) takes few values: solve each once
    inside = (distinct[:, None] - THETAS) ** 2 <= z * z * variance
    low, high = np.where(inside, THETAS, np.inf).min(-1), np.where(inside, THETAS, -np.inf).max(-1)
    return low[where].reshape(value.shape)[()], high[where].reshape(value.shape)[()]


# --- tests ------------------------------------------------------------------------------------------

def mann_whitney(x, y) -> tuple[np.ndarray, np.ndarray]:
    """(p that X is stochastically greater than Y, p that it is smaller): one-sided exact
    Mann-Whitney rank tests (the exact null distribution of U, no normal approximation) over the
    last axis; leading axes broadcast (many simulated grids at once). No runs on a side: p = 1."""
    from scipy.stats import mannwhitneyu
    x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
    if not (x.shape[-1] and y.shape[-1]):
        one = np.ones(np.broadcast_shapes(x.shape[:-1], y.shape[:-1]))[()]
        return one, one
    return (mannwhitneyu(x, y, alternative="greater", method="exact", axis=-1).pvalue[()],
            mannwhitneyu(x, y, alternative="less", method="exact", axis=-1).pvalue[()])


def t_test_above(x, margin: float) -> tuple[np.ndarray, np.ndarray]:
    """(p that mean(X) > margin, p that mean(X) < margin): one-sided one-sample t tests over the
    last axis. Fewer than 2 runs or no spread: p = 1 both ways."""
    from scipy import stats as st
    x = np.asarray(x, np.float64)
    n = x.shape[-1]
    if n < 2:
        one = np.ones(x.shape[:-1])[()]
        return one, one
    sd = x.std(ddof=1, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (x.mean(-1) - margin) / (sd / np.sqrt(n))
    ok = sd > 0
    return (np.where(ok, st.t.sf(t, n - 1), 1.0)[()], np.where(ok, st.t.cdf(t, n - 1), 1.0)[()])


def welch_test(x, y, shift: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """(p that mean(X) - mean(Y) > shift, p that it is < shift): one-sided Welch t tests over the last
    axis (leading axes broadcast). Fewer than 2 runs a side or no spread: p = 1 both ways."""
    from scipy import stats as st
    x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
    n, m = x.shape[-1], y.shape[-1]
    shape = np.broadcast_shapes(x.shape[:-1], y.shape[:-1])
    if n < 2 or m < 2:
        return np.ones(shape)[()], np.ones(shape)[()]
    vx, vy = x.var(ddof=1, axis=-1) / n, y.var(ddof=1, axis=-1) / m
    total = vx + vy
    ok = total > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (x.mean(-1) - y.mean(-1) - shift) / np.sqrt(total)
        df = np.where(ok, total ** 2 / (vx ** 2 / (n - 1) + vy ** 2 / (m - 1)), 1.0)
    return np.where(ok, st.t.sf(t, df), 1.0)[()], np.where(ok, st.t.cdf(t, df), 1.0)[()]


def median(scores, level: float = LEVEL) -> Estimate:
    """The median run score with an order-statistic interval for the median, interpolated between
    neighbouring order statistics (Hettmansperger & Sheather 1986): it needs no shape of the returns,
    so it covers on skewed and bimodal returns (a share of seeds failing) where a mean's t interval
    does not (report_calibration.md). Below 6 runs no pair of order statistics reaches 95% (5 runs:
    the range covers 93.8%): the range is given with that coverage in `why`, as a cell's note."""
    x = np.sort(strata(scores)[0])
    n = len(x)
    if n == 0:
        return Estimate(float("nan"), -np.inf, np.inf, "no runs")
    value = float(np.median(x))
    low, high, note = median_interval(x, level)
    return Estimate(value, float(low), float(high), note) if n >= 2 else Estimate(value, -np.inf, np.inf, "1 seed")


def median_and_mean(returns) -> str:
    """How the reports give a score over seeds: 'median [95% CI]; mean m' (the median's order-statistic
    interval covers on bimodal returns where a mean's t interval does not); one seed: its return alone;
    none: 'n/a'."""
    returns = np.asarray(returns, np.float64)
    if len(returns) < 2:
        return f"{float(returns[0]):.1f}" if len(returns) else "n/a"
    return f"{median(returns)}; mean {returns.mean():.1f}"


def order_coverage(n: int, k: int) -> float:
    """P(x_(k) <= median <= x_(n+1-k)) for n continuous draws (k counted from 1): 1 - 2 Binom(k - 1; n, 1/2)."""
    from scipy.stats import binom
    return float(1 - 2 * binom.cdf(k - 1, n, 0.5))


def median_interval(x: np.ndarray, level: float = LEVEL) -> tuple[np.ndarray, np.ndarray, str]:
    """(low, high, note) of the median's interpolated order-statistic interval; x sorted along its last
    axis (leading axes broadcast); note: '' or the coverage when even the range falls short of level."""
    n = x.shape[-1]
    if n < 2:
        return np.full(x.shape[:-1], -np.inf)[()], np.full(x.shape[:-1], np.inf)[()], "1 seed"
    cover = [order_coverage(n, k) for k in range(1, n // 2 + 1)]
    k = max([i + 1 for i, c in enumerate(cover) if c >= level] or [1])
    if cover[k - 1] < level or k == len(cover):  # the range falls short, or no pair further in
        note = "" if cover[k - 1] >= level else f"the range: {100 * cover[k - 1]:.1f}% coverage"
        return x[..., k - 1][()], x[..., n - k][()], note
    gap = (cover[k - 1] - level) / (cover[k - 1] - cover[k])  # interpolate towards the next pair in
    lam = (n - k) * gap / (k + (n - 2 * k) * gap)
    low = (1 - lam) * x[..., k - 1] + lam * x[..., k]
    high = (1 - lam) * x[..., n - k] + lam * x[..., n - k - 1]
    return low[()], high[()], ""


def holm(pvalues) -> np.ndarray:
    """Holm's step-down adjusted p-values (last axis: the family): rejecting where adjusted p < alpha
    keeps the chance of any false rejection in the family below alpha, whatever the dependence."""
    p = np.asarray(pvalues, np.float64)
    m = p.shape[-1]
    order = np.argsort(p, axis=-1)
    ranked = np.take_along_axis(p, order, -1) * (m - np.arange(m))
    ranked = np.minimum(np.maximum.accumulate(ranked, axis=-1), 1.0)
    out = np.empty_like(ranked)
    np.put_along_axis(out, order, ranked, -1)
    return out


def at_least(pvalues, u: int) -> np.ndarray:
    """The p-value of "at least u of these hypotheses are false" from independent p-values, one per
    hypothesis (last axis), valid whichever u - 1 hypotheses are false (Benjamini & Heller 2008's
    partial conjunction): twice the smaller of Fisher's and Simes' combinations of the k = n - u + 1
    largest (Bonferroni over the two). Fisher's alone sums the u - 1 true hypotheses' uniform p-values
    into its statistic when exactly u are false, and then holds the claim on at most a third of grids
    however large the effect; Simes' alone, min over i of k p_(u-1+i) / i, is weak when every
    hypothesis is false by a little (report_calibration.md has both)."""
    from scipy import stats as st
    p = np.sort(np.asarray(pvalues, np.float64), axis=-1)
    k = p.shape[-1] - u + 1
    if k < 1:
        return np.ones(p.shape[:-1])
    largest = p[..., -k:]
    fisher = st.chi2.sf(-2 * np.log(np.maximum(largest, 1e-300)).sum(-1), 2 * k)
    simes = (largest * k / np.arange(1, k + 1)).min(-1)
    return np.minimum(1.0, 2 * np.minimum(fisher, simes))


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


# --- what a test can find ---------------------------------------------------------------------------

def at_power(power: Callable[[float], float], shifts: np.ndarray, target: float = 0.8) -> float:
    """The shift at which power(shift) (a share of simulated grids held, rising with the shift) reaches
    `target`: bisection over `shifts`, then linear between the two neighbours (the grid's step alone
    would overstate the effect needed, by up to a step); NaN when the largest shift is not enough."""
    top = power(shifts[-1])
    if top < target:
        return float("nan")
    low, high, p_low, p_high = -1, len(shifts) - 1, 0.0, top  # power(shifts[high]) >= target > power(shifts[low])
    while high - low > 1:
        mid = (low + high) // 2
        p = power(shifts[mid])
        low, high, p_low, p_high = (low, mid, p_low, p) if p >= target else (mid, high, p, p_high)
    if low < 0:
        return float(shifts[high])
    return float(shifts[low] + (target - p_low) / (p_high - p_low) * (shifts[high] - shifts[low]))


def detectable_improvement(n: int, m: int, alpha: float, power: float = 0.8, draws: int = 20000) -> float:
    """The P(X > Y) that a one-sided exact Mann-Whitney test at `alpha` finds with `power` at n v m
    runs (normal runs, X shifted by detectable_shift sds); NaN when no shift up to 5 sd gets there (at
    5 v 5 no p-value is below 1/252)."""
    from scipy.stats import norm
    return float(norm.cdf(detectable_shift(n, m, alpha, power, draws) / np.sqrt(2)))


def detectable_shift(n: int, m: int, alpha: float, power: float = 0.8, draws: int = 20000) -> float:
    """The shift of normal runs, in sds, that the exact one-sided Mann-Whitney test (mann_whitney) at
    `alpha` finds with `power` at n v m runs, by simulation: `draws` grids (the same at every shift, so
    power rises with it; 20,000: the power's Monte-Carlo sd is 0.3 points, where 1,000 draws left
    1.3), read between shifts 1/16 sd apart; NaN when 5 sd are not enough."""
    return _detectable_shift(int(n), int(m), float(alpha), float(power), int(draws))


@functools.lru_cache(maxsize=None)
def _detectable_shift(n, m, alpha, power, draws):
    rng = np.random.default_rng(12345)
    x, y = rng.normal(size=(draws, n)), rng.normal(size=(draws, m))
    return at_power(lambda d: float(np.mean(mann_whitney(x + d, y)[0] < alpha)), np.linspace(0.0, 5.0, 81), power)


def detectable_shift_t(n: int, alpha: float, power: float = 0.8) -> float:
    """The mean shift, in sds of a run, that a one-sided one-sample t test at `alpha` finds with
    `power` at n runs (the noncentral t distribution); NaN below 2 runs."""
    from scipy import optimize
    from scipy import stats as st
    if n < 2:
        return float("nan")
    crit = st.t.isf(alpha, n - 1)
    return float(optimize.brentq(lambda d: st.nct.sf(crit, n - 1, d * np.sqrt(n)) - power, 0.0, 50.0))

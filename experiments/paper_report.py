"""Across the paper's tasks: aggregate scores and the paper's claims, each held / not held / unclear.

    python experiments/paper_report.py experiments/results/paper [--bounds FILE] [--out DIR] > claims.md

Reads every run directory below the given directory (experiments/paper.py's per-task experiments).
Only the paper's ten tasks count (plot.PAPER_TASKS); any other env (the toy
`fast`) is named and left out.

Scores. A run's score is its final reward history (baselines' mean return of its last 100 training
episodes); "speed" is the mean of its reward history over all logged epochs (the area under its
curve). Normalised scores are (score - random) / (reference - random) with fixed per-task bounds
from --bounds (default experiments/results/paper/bounds.yaml: a uniform-random policy's return
measured by experiments/random_returns.py, and a fixed reference return with its source), never
from the runs; a task without bounds is an error. MARGIN (0.1) is a tenth of that span.

Seeds. Seed k of every variant is the same start (experiments/paper.py gives it one key in all 8:
the same initial networks and first env states). A claim that picks a best noise among gaussian, ou
and adaptive is cross-fitted: it picks on the even seeds and is tested on the odd ones, picks on the
odd seeds and is tested on the even ones, and the two halves are tested together, so every seed is
tested and none under a choice it made. Claims that pick nothing use every finished seed; the noise
claims compare with every seed of "none".

Verdicts: held / not held / unclear; "unclear" is never "held", absence of evidence never evidence
of absence. Every claim, directional (marked * in the table: "A beats B") or equivalence ("within
MARGIN"), has a one-sided p-value that it holds and one that it does not, and all FAMILY_SIZE (15) are
one family under Holm's method: held where the first adjusted p is below ALPHA (0.05), not held where
the second is. So on any grid the chance that any claim is held wrongly is below 5%, at every null
boundary at once (experiments/results/report_calibration.md measures each claim and the family).
- "PDDPG learns faster" (per task): exact one-sided Mann-Whitney tests of speed, PDDPG v DDPG without
  noise, every seed.
- "noise helps PDDPG": P(X > Y) of the cross-fitted best noise's runs over "none"'s, tested by
  permutation (PERMS shuffles of a seed's 4 variants, the whole cross-fitting redone each time: under
  "no variant differs" a seed's variants are exchangeable). Testing the cross-fitted runs as if they
  were independent draws would not keep the level (6-7% at a nominal 5%): each half's choice leans on
  the other half's runs. The P printed beside it has a descriptive interval (it ignores the choice).
- ant "DDPG's curve falls" / "PDDPG's curve holds": the fall D is the mean curve's largest drop from
  any logged point to the end (curves compared at env steps). "Falls" (D > MARGIN): each run's drop
  from the peak chosen on the other half's mean curve, one-sided t test against MARGIN; a chosen peak
  can only miss the true one, so these drops estimate at most D and the test keeps its level.
  "Holds" (D < MARGIN) is an intersection-union test (Berger 1982): every point's mean drop to the end
  must be shown below MARGIN by its own one-sided t test (the largest p-value): no peak is chosen, so
  a peaked curve whose peak a choice would miss cannot pass for a flat one. A rising curve or a
  plateau is decided by its data (its points' drops are at or below 0: held when precise enough),
  not called unclear. The printed interval of D runs from the cross-fitted drops' 97.5% lower bound to
  the largest of the points' 97.5% upper bounds: at least 95% by construction.
- "ahead on 8 of 10": per task, P(PDDPG with its cross-fitted best noise > DDPG with its), tested by
  permutation of a seed's 6 noisy variants. Held when at least 8 tasks are shown ahead, not held when
  at least 3 are shown behind, by partial-conjunction tests (stats.at_least: twice the smaller of
  Fisher's and Simes' combinations of the 3 (8) largest tasks' p-values, Benjamini & Heller 2008) that
  keep their level whichever tasks are ahead. (Ahead on 2 tasks and level on 8 stays unclear: no test
  tells "level" from "slightly ahead".)
- "best noise beats best noise, across tasks": the tasks' mean of that P(X > Y), tested by the same
  permutations: it pools the tasks, and has power where each task alone has little.
- "no clear difference" (marginal gain): two one-sided Welch tests (TOST) that the normalised mean
  difference is above -MARGIN and below MARGIN (held: the larger p); not held: shown outside (the
  smaller of the two outward tests' p, doubled).
- "noise does not help": every noise's gain over none (normalised mean difference, every seed, no
  choice made) shown below MARGIN by its own Welch test (intersection-union: the largest p): a
  cross-fitted best underestimates the best noise's gain and would hold the claim too often when one
  noise gains the margin. Not held: some noise's gain shown above MARGIN (the smallest p, times 3).
Too few runs give no test and no interval: unclear. Each claim's "detectable" cell is computed by
simulating that claim's own rule (normal runs, at Holm's first step, ALPHA / FAMILY_SIZE; "ahead on 8 of
10" at its second, since wherever 8 tasks are ahead "across tasks" is held first): for a directional
claim the effect it finds 80% of the time at the runs it had, so an "unclear" reads as "below about
that, or none", stated as P(X > Y) and as the shift of normal runs in sds to 3 decimals (what was
simulated; a P to 2 decimals, read back, moved the power by up to 5 points), ant's fall in the span's
units at the grid's own spread of a run's drop (the margin over that spread decides it); for an
equivalence claim the spread of runs at which it is held 80% of the time when there is no difference at
all. Rank tests: 20,000 simulated draws; ant and the equivalence claims: 10,000; the permutation tests:
GRIDS (1,000) grids with the report's own permutations ("across tasks": each grid's null from POOLED
shuffles, see detectable_across). The mean differences beside the equivalence claims carry studentized
permutation intervals (stats.permutation_interval: 95% on skewed and bimodal returns too, where Welch's t
interval, which their tests use, covers 97-98%). tests/test_paper_report.py
checks each cell by simulating the report at that effect.

Measured (experiments/results/report_calibration.md, experiments/report_calibration.py; 10 seeds): on
400 null grids any directional claim is held on 1.0%; with all six equivalence claims false by a hair
(1,000 grids) any of them on 0.2% (each on its own 95% interval, as before: 20.5%); "noise does not help"
with one noise gaining the margin on 0.2% (the cross-fitted gain: 8.8%; 2,000 grids); ant at a fall of
exactly the margin (2,000 grids a shape), "holds" on 0.0% of flat and peaked curves (the cross-fitted
drop: 3.2% and 10.4%), "falls" on 0.8% and 0.2%, and the fall's interval covers it on 96.7% and 97.1%
(the cross-fitted drop's: 93.4% and 87.0%); rising curves are held to hold on 100% (the old rule: 0.1%,
unclear). Each detectable cell, simulated at its effect with nothing else moved (800 grids: Monte-Carlo
sd 1.4 points), is held on 77.5-83.2% (target 80%; 80.1% on average, a spread Monte-Carlo error gives: chi-square
p 0.16; before, 77.7-89.3% on 300 grids); "ahead on 8 of 10"
on exactly 8 tasks reaches 80% at no effect up to 4 sd, and at 4 sd is held on 32.2% where its cell
states 33.6% (before: 32.0% where it stated 39%). The mean differences' permutation intervals cover
94.9-95.3% on normal, lognormal and bimodal returns (Welch's t intervals, printed before: 97-98% on the
latter two), 93.0-94.2% where one side spreads 3x the other (Welch's: 94.7-95.0%).

Runs. Only finished runs count (the others are listed as missing; with --stopped, a task none of whose
runs finished, a grid stopped by a deadline, is read at the last env step all its runs reached, and the
report names that step); a run whose metrics.jsonl does not
parse (a line torn by a kill) is listed as unreadable; a finished run without a reward history, or
whose reward history turned NaN (null) after finite values (diverged), is listed as dropped with why.
Runs that must not be pooled are refused in one line naming them and the field, exit 2: one (task,
algo, noise, seed) found twice, a task's runs of different train.total_steps, or configs that differ
in anything but the seed and the variant (plotting.pooling_refusal).
"""
from __future__ import annotations

from pddpg_jax import guard  # first: a bad environment (MUJOCO_GL) is one line, not a traceback

import argparse
import functools
import itertools
import os
import platform
import sys
from typing import NamedTuple

import numpy as np
import yaml

from pddpg_jax import stats
from pddpg_jax.config import ConfigError
from pddpg_jax.plotting import (ACTION_NOISES, NOISES, PAPER_TASKS, curve, dropped_lines, final, find_runs,
                                finished_and_missing, groups, interval_figure, missing_lines, read_stopped,
                                refuse_pooling, RefusedRuns, stopped_lines, trained_on, unreadable_lines,
                                usable_and_dropped)
from pddpg_jax.rundir import RunDirError

BOUNDS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "results", "paper", "bounds.yaml")
MARGIN = 0.1  # a tenth of a task's random-to-reference span: what "marginal" and "falls" are measured against
TASKS = PAPER_TASKS
ALPHA = 0.05   # the family's level (Holm over every claim)
FAMILY_SIZE = 15  # the claims claim_decisions makes, directional and equivalence: one Holm family
PERMS = 2000   # permutations of a cross-fitted test


class MissingBounds(ValueError):
    pass


class Claim(NamedTuple):
    claim: str
    task: str
    verdict: str      # held | not held | unclear
    numbers: str
    p: str            # directional claims: Holm-adjusted p held / p not held
    detectable: str   # the effect the claim's test finds 80% of the time at the runs it had


# --- bounds and scores ---------------------------------------------------------------------------

def load_bounds(path: str = BOUNDS) -> dict[str, tuple[float, float]]:
    """{task: (random, reference)} from a bounds file (see experiments/results/paper/bounds.yaml)."""
    with open(path) as f:
        tasks = (yaml.safe_load(f) or {}).get("tasks") or {}
    return {t: (float(b["random"]), float(b["reference"])) for t, b in tasks.items()
            if b and b.get("random") is not None and b.get("reference") is not None}


def normalise(scores, task: str, bounds: dict) -> np.ndarray:
    if task not in bounds:
        raise MissingBounds(f"no normalisation bounds for task {task!r} (random and reference returns) in the "
                            f"bounds file; measure its random return with experiments/random_returns.py and add "
                            f"a fixed reference")
    random, reference = bounds[task]
    if not reference > random:
        raise MissingBounds(f"task {task!r}: reference {reference} must be above random {random}")
    return (np.asarray(scores, np.float64) - random) / (reference - random)


def speed(runs) -> np.ndarray:
    """Each run's mean reward history over its logged epochs (the area under its curve)."""
    return np.asarray([np.mean([r["reward_history"] for r in run.rows if r.get("reward_history") is not None]
                               or [np.nan]) for run in runs])


# --- the scores, as arrays --------------------------------------------------------------------------

VARIANTS = tuple((a, n) for a in ("DDPG", "PDDPG") for n in NOISES)  # the rows of Scores' arrays


def row(algo: str, noise: str) -> int:
    return VARIANTS.index((algo, noise))


class Scores(NamedTuple):
    """A grid's normalised scores, per task: arrays (..., variant, seed) (VARIANTS' order; NaN where
    a run is missing), leading axes for many simulated grids at once. Seed k of every variant is the
    same start (experiments/paper.py gives it one key in all variants: same initial networks, same
    first env states), so a column is a seed across variants."""
    final: dict     # {task: (..., 8, seeds)} final reward history
    speed: dict     # {task: (..., 8, seeds)} mean reward history over the epochs
    curves: dict    # {task: (..., 8, seeds, epochs)} reward history at the epochs every run logged (ant)
    seeds: dict     # {task: (seeds,)} the seed numbers of the columns
    epochs: dict    # {task: (epochs,)}: the env steps of the curves' points


def scores_of(by_group: dict, bounds: dict, curve_tasks=("ant",)) -> Scores:
    """Scores from finished runs (by_group), normalised with the fixed bounds."""
    final_, speed_, curves_, seeds_, epochs_ = {}, {}, {}, {}, {}
    for task in TASKS:
        groups_ = [by_group.get((task, a, n), []) for a, n in VARIANTS]
        seeds = sorted({r.seed for runs in groups_ for r in runs})
        if not seeds:
            continue
        col = {s: i for i, s in enumerate(seeds)}
        lo, hi = normalise(np.array([0.0, 1.0]), task, bounds)  # raises for a task without bounds
        final_[task], speed_[task] = (np.full((len(VARIANTS), len(seeds)), np.nan) for _ in range(2))
        for v, runs in enumerate(groups_):
            cols = [col[r.seed] for r in runs]
            final_[task][v, cols] = normalise(final(runs), task, bounds)
            speed_[task][v, cols] = normalise(speed(runs), task, bounds)
        seeds_[task] = np.asarray(seeds)
        if task in curve_tasks:
            everyone = [r for runs in groups_ for r in runs]
            epochs, _ = curve(everyone, "reward_history", x="env_steps")  # env steps: epochs differ by epoch_steps
            values = np.full((len(VARIANTS), len(seeds), len(epochs)), np.nan)
            for v, runs in enumerate(groups_):
                if runs and len(epochs):
                    e, vals = curve(runs, "reward_history", x="env_steps")
                    keep = np.isin(e, epochs)
                    values[v, [col[r.seed] for r in runs]] = normalise(vals[:, keep], task, bounds)
            curves_[task], epochs_[task] = values, np.asarray(epochs)
    return Scores(final_, speed_, curves_, seeds_, epochs_)


def complete(a: np.ndarray, seeds: np.ndarray, seed_axis: int = -1):
    """(a, seeds) with only the seeds every row of a has (one grid: a 2-D array); simulated grids
    (more axes) are complete already."""
    if a.ndim > 2:
        return a, seeds
    keep = np.isfinite(a).all(axis=0 if seed_axis == -1 else 1)
    return np.compress(keep, a, axis=seed_axis), seeds[keep]


# --- cross-fitting and its test ---------------------------------------------------------------------

def crossfit(candidates: np.ndarray, even: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each seed's score under the candidate chosen on the other half of the seeds: candidates
    (..., k, seeds); the best on the even seeds (highest mean) is taken on the odd seeds, the best on
    the odd ones on the even seeds, so every seed tests a choice it did not make. (scores (..., seeds),
    chosen on even, chosen on odd)."""
    on_even, on_odd = candidates @ even, candidates @ ~even  # sums over each half: its means' order
    on_even, on_odd = on_even.argmax(-1), on_odd.argmax(-1)
    pick = np.where(even, on_odd[..., None], on_even[..., None])  # (..., seeds)
    return np.take_along_axis(candidates, pick[..., None, :], -2)[..., 0, :], on_even, on_odd


def permuted(stack: np.ndarray, rng, perms: int) -> np.ndarray:
    """`perms` copies of stack (..., variants, seeds), the variants shuffled within each seed:
    (..., perms, variants, seeds). Under "no variant differs" a seed's variants are exchangeable (they
    share its start), so these are draws of the grid under that null. Each leading index (a simulated
    grid) gets shuffles of its own: shared ones would make the grids' p-values move together (near
    the permutations' floor, whether a set of shuffles holds one that keeps the better rows apart
    decides the p-value more than the data), and a rate measured over grids would mislead."""
    orders = _orders(stack.shape[-2])
    pick = rng.integers(0, len(orders), size=stack.shape[:-2] + (perms, stack.shape[-1]))  # an order per seed
    return np.take_along_axis(stack[..., None, :, :], np.swapaxes(orders[pick], -1, -2), -2)


@functools.lru_cache(maxsize=None)
def _orders(k: int) -> np.ndarray:
    """Every order of k rows, (k!, k): a uniform draw among them is a uniform shuffle, without sorting
    random keys (the simulations behind the "detectable" cells shuffle billions of rows)."""
    return np.array(list(itertools.permutations(range(k))), np.intp).reshape(-1, k)


def p_values(value: np.ndarray, null: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(p of value being this high, p of it being this low) against null draws (..., perms)."""
    n = null.shape[-1]
    v = np.asarray(value)[..., None]
    return (1 + (null >= v - 1e-12).sum(-1)) / (n + 1), (1 + (null <= v + 1e-12).sum(-1)) / (n + 1)


def noise_gain_auc(stack: np.ndarray, even: np.ndarray) -> np.ndarray:
    """P(PDDPG with its cross-fitted best noise > PDDPG without noise, every seed): stack rows none,
    gaussian, ou, adaptive."""
    return stats._improvement(crossfit(stack[..., 1:, :], even)[0], stack[..., 0, :])


def best_vs_best_auc(stack: np.ndarray, even: np.ndarray) -> np.ndarray:
    """P(PDDPG with its cross-fitted best noise > DDPG with its): stack rows PDDPG gaussian, ou,
    adaptive, then DDPG's."""
    return stats._improvement(crossfit(stack[..., :3, :], even)[0], crossfit(stack[..., 3:, :], even)[0])


def drops(curves: np.ndarray, even: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each run's drop from the peak epoch to its final epoch (curves (..., seeds, epochs)), the
    peak chosen on the other half's mean curve (cross-fitted); (drops, peak on even, peak on odd)."""
    on_even = (np.swapaxes(curves, -1, -2) @ even).argmax(-1)  # the halves' summed curves peak where their means do
    on_odd = (np.swapaxes(curves, -1, -2) @ ~even).argmax(-1)
    pick = np.where(even, on_odd[..., None], on_even[..., None])
    return np.take_along_axis(curves, pick[..., None], -1)[..., 0] - curves[..., -1], on_even, on_odd


# --- verdicts --------------------------------------------------------------------------------------

class Decision(NamedTuple):
    """One claim's evidence: one-sided p-values that it is true (p_held) and that it is false (p_not),
    decided with every other claim under Holm. Directional claims ("A beats B") are marked * in the
    table; the others are equivalence claims ("within the margin"), tested as such (TOST, IUT)."""
    claim: str
    task: str
    directional: bool
    p_held: np.ndarray
    p_not: np.ndarray
    verdict: np.ndarray    # unused (0): every verdict comes from decide()
    unclear: np.ndarray    # True: unclear whatever the p-values say (too few runs, no information)
    numbers: str
    detectable: str


def decide(decisions: list[Decision], alpha: float = ALPHA) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
    """(verdicts, Holm-adjusted p_held, p_not) of every claim as one family: held where the adjusted
    p_held < alpha, not held where the adjusted p_not < alpha, so the chance that any claim,
    directional or equivalence, is held wrongly (or not held wrongly) stays below alpha."""
    shape = np.shape(decisions[0].p_held) if decisions else ()
    held = stats.holm(np.stack([np.broadcast_to(d.p_held, shape) for d in decisions], -1)) if decisions else None
    not_ = stats.holm(np.stack([np.broadcast_to(d.p_not, shape) for d in decisions], -1)) if decisions else None
    out = []
    for j, d in enumerate(decisions):
        word = np.where(held[..., j] < alpha, 1, np.where(not_[..., j] < alpha, -1, 0))
        out.append(np.where(d.unclear, 0, word))
    return out, held, not_


WORDS = {1: "held", -1: "not held", 0: "unclear"}


def _f(x, digits: int = 2) -> str:
    return f"{float(x):.{digits}f}" if np.ndim(x) == 0 else "-"


def _fe(e: stats.Estimate) -> str:
    return e.fmt() if np.ndim(e.value) == 0 else "-"


# --- the claims' tests -----------------------------------------------------------------------------

PERMUTATION_INTERVALS = "studentized permutation intervals"  # beside the equivalence claims


def difference(x: np.ndarray, y: np.ndarray) -> stats.Estimate:
    """mean(X) - mean(Y) with its studentized permutation interval, which covers 95% on skewed and bimodal
    returns where Welch's t interval covers 97-98% (stats.permutation_interval). Many simulated grids at
    once (leading axes): the values alone, as no text of theirs is printed."""
    if np.ndim(x) == 1:
        return stats.permutation_interval(x, y)
    return stats.Estimate(x.mean(-1) - y.mean(-1), -np.inf, np.inf)


def equivalent(x: np.ndarray, y: np.ndarray, margin: float = MARGIN) -> tuple[np.ndarray, np.ndarray]:
    """(p that |mean(X) - mean(Y)| < margin, p that it is >= margin): two one-sided Welch tests (TOST:
    the larger of the two p-values), and the smaller of the two tests of being outside, doubled."""
    above_low, _ = stats.welch_test(x, y, -margin)
    _, below_high = stats.welch_test(x, y, margin)
    above_high, _ = stats.welch_test(x, y, margin)
    _, below_low = stats.welch_test(x, y, -margin)
    return np.maximum(above_low, below_high), np.minimum(1.0, 2 * np.minimum(above_high, below_low))


def all_below(gains: list[tuple[np.ndarray, np.ndarray]], margin: float = MARGIN) -> tuple[np.ndarray, np.ndarray]:
    """(p that every gain is below margin, p that some gain is above it) from [(X, Y), ...], each gain
    mean(X) - mean(Y). "The best is below the margin" is an intersection of "each is below": an
    intersection-union test (Berger 1982) holds it at level alpha when each Welch test rejects at
    alpha (the largest p-value), with no choice made, so no best is underestimated by choosing it on
    noise. "Some gain is above" takes the smallest p-value times their number (Bonferroni)."""
    tests = [stats.welch_test(x, y, margin) for x, y in gains]
    above, below = np.stack([t[0] for t in tests], -1), np.stack([t[1] for t in tests], -1)
    return below.max(-1), np.minimum(1.0, len(tests) * above.min(-1))


class Fall(NamedTuple):
    """The evidence on a curve's fall D = max over epochs of (mean curve - its final value)."""
    p_falls: np.ndarray   # p that D > MARGIN: cross-fitted drops (a choice made on the other half can
    #                       only miss the peak, so these drops estimate at most D: a valid lower side)
    p_holds: np.ndarray   # p that D < MARGIN: every epoch's drop to the end shown below it (IUT)
    interval: stats.Estimate  # of D: low, the cross-fitted 97.5% bound; high, every epoch's 97.5% bound
    on_even: np.ndarray   # the cross-fitted peaks
    on_odd: np.ndarray
    drops: np.ndarray     # each run's cross-fitted drop (..., seeds): its spread states the "detectable" cell


def drops_to_end(curves: np.ndarray) -> np.ndarray:
    """Every logged point's drop to the end, run by run: (..., epochs - 1, seeds)."""
    return np.swapaxes(curves[..., :-1] - curves[..., -1:], -1, -2)


def holds_p(to_end: np.ndarray, margin: float = MARGIN) -> np.ndarray:
    """p that every point's mean drop to the end is below margin (IUT: the largest of their t tests' p)."""
    return stats.t_test_above(to_end, margin)[1].max(-1)


def fall(curves: np.ndarray, even: np.ndarray, margin: float = MARGIN) -> Fall:
    """A curve's fall from its peak to its end, curves (..., seeds, epochs). "Holds" (D < margin) is an
    intersection over epochs of "this epoch's mean is less than margin above the end's", held when
    each one-sided t test rejects (the largest p): a peak that the data cannot locate is no loophole,
    since every epoch is tested, and a rising curve (its peak at the end) or a plateau is decided by
    its data like any other. "Falls" (D > margin) tests the cross-fitted drops, which can only
    underestimate D. The interval's ends are each a 97.5% bound, so it covers D at least 95%."""
    d, on_even, on_odd = drops(curves, even)
    p_falls, _ = stats.t_test_above(d, margin)
    to_end = drops_to_end(curves)
    each = stats.t_interval(to_end.mean(-1), [(to_end, 1.0)])
    low = stats.t_interval(d.mean(-1), [(d, 1.0)]).low
    high = np.maximum(np.max(each.high, -1), 0.0)  # the last epoch's drop to itself is 0
    return Fall(p_falls, holds_p(to_end, margin), stats.Estimate(d.mean(-1)[()], np.minimum(low, high)[()], high[()]),
                on_even, on_odd, d)


# --- what a test can find (each by simulating its own rule) ------------------------------------------

def norm_p(shift: float) -> float:
    """P(X > Y) of normal runs `shift` sds apart."""
    from scipy.stats import norm
    return float(norm.cdf(shift / np.sqrt(2)))


def effect_text(shift: float) -> str:
    """A detectable effect as a cell states it: P(X > Y) and the shift of normal runs it is, in sds, to 3
    decimals: the calibration and the tests simulate the cell at that shift (a P rounded to 0.01 moves
    the power by several points near 0.9, where a P of 0.91 read back from the cell gave 85%)."""
    return f"P(X > Y) >= {norm_p(shift):.3f} (a shift of {shift:.3f} sd)"


def detectable_p(n: int, m: int, alpha: float) -> str:
    """What an exact one-sided Mann-Whitney test at alpha finds 80% of the time at n v m runs."""
    d = stats.detectable_shift(n, m, alpha)
    return f"{effect_text(d)} ({n} v {m} runs; simulated)" if np.isfinite(d) else f"nothing ({n} v {m} runs)"


SHIFTS = np.linspace(0.0, 4.0, 33)  # in sds of a run (steps of 1/8): where the simulated power is looked at
at_power = functools.partial(stats.at_power, shifts=SHIFTS)
GRIDS = 1000  # simulated grids behind a permutation test's detectable cell: its power's Monte-Carlo sd is 1.3 points


def crossfit_p(kind: str, base: np.ndarray, shift: float, perms: int, seed: int = 1) -> np.ndarray:
    """Permutation p-values of a cross-fitted claim (kind "noise": noise helps PDDPG, rows none and 3
    noises; "best": PDDPG's best noise over DDPG's, rows 3 + 3) on grids base (grids, rows, seeds) with
    `shift` added to the rows the claim says are better: the report's own statistic, permutations and
    p-values, `perms` shuffles of each grid, 100 grids at a time."""
    statistic, better = (noise_gain_auc, np.arange(4) >= 1) if kind == "noise" else (best_vs_best_auc, np.arange(6) < 3)
    even = np.arange(base.shape[-1]) % 2 == 0
    rng = np.random.default_rng(seed)
    grid = base + shift * better[:, None]
    return np.concatenate([p_values(statistic(g, even), statistic(permuted(g, rng, perms), even))[0]
                           for g in np.split(grid, range(100, len(grid), 100))])


@functools.lru_cache(maxsize=None)
def detectable_crossfit(kind: str, seeds: int, alpha: float, perms: int = PERMS, grids: int = GRIDS) -> float:
    """The shift of the better rows (in sds; normal runs) at which a cross-fitted permutation test at
    alpha is held on 80% of simulated grids; NaN when 4 sd are not enough."""
    rows = 4 if kind == "noise" else 6
    base = np.random.default_rng(2024).normal(size=(grids, rows, seeds))
    return at_power(lambda d: np.mean(crossfit_p(kind, base, d, perms) < alpha))


@functools.lru_cache(maxsize=None)
def detectable_eight(seeds: int, alpha: float, perms: int = PERMS, grids: int = GRIDS) -> tuple[float, float]:
    """The shift (sds) of PDDPG's noises over DDPG's on exactly 8 tasks (none on the other 2: the claim
    at its weakest) at which "ahead on 8 of 10" is held on 80% of simulated grids at alpha: each grid's
    10 tasks' permutation p-values simulated by the report's own test (crossfit_p, 10 independent tasks
    a grid, 2 of them without the shift: their p-values are not uniform, since the statistic's ties count
    against it, and uniform ones held the claim on 37% of grids where the report held it on 32%),
    combined by the report's partial conjunction (stats.at_least). Returns (that shift, or NaN; the
    share of grids held at the largest shift, 4 sd)."""
    rng = np.random.default_rng(2025)
    base = rng.normal(size=(grids * 10, 6, seeds))
    null = crossfit_p("best", base[grids * 8:], 0.0, perms).reshape(grids, 2)

    @functools.lru_cache(maxsize=None)  # the largest shift is asked for twice
    def power(d):
        p = crossfit_p("best", base[:grids * 8], d, perms).reshape(grids, 8)
        return float(np.mean(stats.at_least(np.concatenate([p, null], -1), 8) < alpha))
    return at_power(power), power(SHIFTS[-1])


POOLED = 200  # shuffles of each simulated grid's tasks whose null's centre and spread are its own


@functools.lru_cache(maxsize=None)
def detectable_across(seeds: int, tasks: int, alpha: float, perms: int = PERMS, grids: int = GRIDS) -> float:
    """The shift (sds) of PDDPG's noises over DDPG's on every task at which "best noise beats best noise,
    across tasks" (the tasks' mean statistic against the mean of their permutations) is held on 80% of
    simulated grids at alpha. The report's `perms` shuffles of every task of 1,000 grids at each shift
    tried would take minutes, so each grid's null is read from POOLED shuffles of its own (its centre and
    spread) and the standardised shape of all grids' nulls pooled (its tail, out where alpha is); the
    report's p-value counts its shuffles at or above the value, a binomial draw around that tail, and
    holds the claim when (1 + count) / (perms + 1) < alpha, so the chance of that is what is averaged
    (the old cell took the tail itself for the p-value, and missed that a grid near alpha is held only
    sometimes). report_calibration.md checks the cell against the report's own permutations."""
    from scipy.stats import binom
    base = np.random.default_rng(2026).normal(size=(grids, tasks, 6, seeds))
    even = np.arange(seeds) % 2 == 0
    better = (np.arange(6) < 3)[:, None]
    most = int(np.ceil(alpha * (perms + 1) - 1)) - 1  # the largest count of shuffles at or above that is held

    def power(d):
        grid = base + d * better
        value = np.mean([best_vs_best_auc(grid[:, t], even) for t in range(tasks)], 0)
        null = np.mean([best_vs_best_auc(permuted(grid[:, t], np.random.default_rng(t), POOLED), even)
                        for t in range(tasks)], 0)  # (grids, POOLED)
        centre, spread = null.mean(-1, keepdims=True), null.std(-1, keepdims=True)
        shape = np.sort(((null - centre) / spread).ravel())  # the nulls' standardised shape, pooled over grids
        z = (value - centre[:, 0]) / spread[:, 0]
        tail = (shape.size - np.searchsorted(shape, z - 1e-12)) / shape.size
        return float(np.mean(binom.cdf(most, perms, tail))) if most >= 0 else 0.0
    return at_power(power)


def detectable_by_simulation(kind: str, seeds: int, tasks: int, alpha: float, perms: int = PERMS) -> str:
    if kind == "noise":
        d, what = detectable_crossfit("noise", seeds, alpha, perms), "each noise over none"
    elif kind == "eight":
        d, most = detectable_eight(seeds, alpha, perms)
        what = f"PDDPG's noises over DDPG's on exactly 8 tasks (none on 2), at {alpha:.5f}"
        if not np.isfinite(d):
            return (f"nothing on exactly 8 tasks (none on 2): at a shift of 4 sd (P(X > Y) = {norm_p(4.0):.3f}) held "
                    f"on {100 * most:.1f}% of {GRIDS} simulated grids at {alpha:.5f} ({seeds} seeds, {perms} "
                    f"permutations)")
    else:
        d, what = detectable_across(seeds, tasks, alpha, perms), f"PDDPG's noises over DDPG's on each of {tasks} tasks"
    return (f"{effect_text(d)}, {what} ({seeds} seeds, {perms} permutations; simulated)" if np.isfinite(d)
            else f"nothing up to 4 sd ({seeds} seeds; {perms} permutations)")


def flat_curves(rng, draws: int, seeds: int, epochs: int, fall_size: float = 0.0) -> np.ndarray:
    """Curves (draws, seeds, epochs) that stay level, then fall linearly by fall_size over the second
    half, each epoch adding N(0, 1/2) (so a run's drop from one epoch to another spreads 1)."""
    t = np.arange(1, epochs + 1) / epochs
    return -fall_size * np.clip(2 * t - 1, 0, 1) + rng.normal(0, np.sqrt(0.5), (draws, seeds, epochs))


@functools.lru_cache(maxsize=None)
def detectable_fall(seeds: int, epochs: int, alpha: float, margin: float, draws: int = 10000) -> float:
    """The fall beyond the margin, in sds of a run's drop, that "DDPG's curve falls" holds on 80% of
    simulated grids at alpha: flat curves falling over their second half (flat_curves), the report's
    rule (fall()), with the margin at `margin` sds of a run's drop (the rule is scale free: only the
    margin over the spread matters; a smaller one leaves more epochs near the peak for the cross-fitted
    choice to land on wrongly, so the fall needed beyond it depends on it)."""
    rng = np.random.default_rng(2027)
    noise = flat_curves(rng, draws, seeds, epochs)
    even = np.arange(seeds) % 2 == 0
    t = np.arange(1, epochs + 1) / epochs
    shape = np.clip(2 * t - 1, 0, 1)
    return at_power(lambda k: np.mean(fall(noise - (margin + k) * shape, even, margin).p_falls < alpha))


def fall_text(seeds: int, epochs: int, alpha: float, spread: float) -> str:
    """The fall "DDPG's curve falls" finds 80% of the time, in the span's units, at a run's drop spreading
    `spread` (the grid's own, to 3 decimals, which the cell states: the calibration simulates at it)."""
    spread = round(float(spread), 3)
    if not spread > 0:
        return f"- (no spread of a run's drop; {seeds} runs)"
    k = detectable_fall(seeds, epochs, alpha, MARGIN / spread)
    if not np.isfinite(k):
        return f"nothing up to {MARGIN:g} + 4 sd of a run's drop ({spread:.3f} here; {seeds} runs)"
    return (f"a fall of {MARGIN + k * spread:.4f} of the span ({MARGIN:g} + {k:.2f} sd) where a run's drop spreads "
            f"{spread:.3f} as here, on a flat curve falling over its second half ({seeds} runs; simulated)")


@functools.lru_cache(maxsize=None)
def equivalence_spread(kind: str, n: int, alpha: float, epochs: int = 0, draws: int = 10000) -> str:
    """The spread of runs (sd, in the span's units) below which an equivalence claim is held on 80% of
    simulated grids at alpha when there is no difference at all, at n runs a side, by its own rule:
    kind "marginal" (TOST, equivalent()), "noise" (each of 3 noises v none, all_below()), "curve"
    (every epoch's drop to the end, fall(), on flat curves; sd: of a run's drop). Each rule is scale
    free, so its p-value at sd 1 and margin m equals its p-value at sd s and margin m s: the answer is
    MARGIN over the 80th percentile of the margin (in sds) that each draw needs (10,000 draws: its
    Monte-Carlo sd is 0.4 points of power), given to 4 decimals."""
    if n < 2:
        return "-"
    from scipy import optimize
    rng = np.random.default_rng(7)

    def p_held(margin):
        if kind == "marginal":
            return equivalent(x, y, margin)[0]
        if kind == "noise":
            return all_below([(x[:, k], y) for k in range(3)], margin)[0]
        return holds_p(to_end, margin)  # fall()'s p_holds, without the rest of fall()
    if kind == "marginal":
        x, y = rng.normal(size=(draws, n)), rng.normal(size=(draws, n))
    elif kind == "noise":
        x, y = rng.normal(size=(draws, 3, n)), rng.normal(size=(draws, n))
    else:
        to_end = drops_to_end(flat_curves(rng, draws, n, epochs))
    # the margin (in sds) at which 80% of draws are held: p_held falls as the margin grows
    need = optimize.brentq(lambda m: np.mean(p_held(m) < alpha) - 0.8, 1e-3, 100.0, xtol=1e-4)
    what = {"marginal": "runs", "noise": "runs", "curve": "a run's drop from one epoch to the end"}[kind]
    return (f"held 80% of the time with no difference if {what} spread <= {MARGIN / need:.4f} of the span "
            f"(simulated; {n} runs)")


def claim_decisions(scores: Scores, rng=None, perms: int = PERMS, alpha: float = ALPHA,
                    detectables: bool = True) -> list[Decision]:
    """The paper's claims as Decisions, from a grid's (or many grids') normalised scores; with
    detectables=False every "detectable" cell is "-" (simulations that only need the verdicts skip
    the seconds those cells' own simulations take)."""
    rng = np.random.default_rng(0) if rng is None else rng
    out = []
    strict = alpha / FAMILY_SIZE  # Holm's first step: the level a claim's "detectable" is stated at
    nothing = np.zeros((), bool)

    def cell(text) -> str:
        return text() if detectables else "-"

    def batch_shape():
        a = next(iter(scores.final.values()))
        return a.shape[:-2]

    def none_p():
        return np.ones(batch_shape())[()]

    def rows(kind: dict, task: str, variants):
        if task not in kind:
            return np.full(batch_shape() + (len(variants), 0), np.nan), np.zeros(0, int)
        return complete(kind[task][..., [row(a, n) for a, n in variants], :], scores.seeds[task])

    for task in ("halfcheetah", "humanoidstandup", "hopper", "ant"):
        stack, seeds = rows(scores.speed, task, [("PDDPG", "none"), ("DDPG", "none")])
        x, y = stack[..., 0, :], stack[..., 1, :]
        pg, pl = stats.mann_whitney(x, y)
        n = len(seeds)
        p = stats.probability_of_improvement(x, y) if np.ndim(pg) == 0 and n else None
        out.append(Decision("PDDPG learns faster than DDPG (no noise; mean reward history over epochs)", task, True,
                            pg, pl, 0, nothing | (n < 2), (f"P = {p.fmt()}; means {_f(x.mean())} vs {_f(y.mean())} of "
                            f"the span; exact Mann-Whitney p = {_f(pg, 4)} ({n} v {n} runs)")
                            if p else f"{n} runs a side",
                            cell(lambda: detectable_p(n, n, strict)) if n >= 2 else "-"))

    ant, ant_seeds = (scores.curves.get("ant"), scores.seeds.get("ant"))
    for algo, should in (("DDPG", "falls"), ("PDDPG", "holds")):
        what = (f"ant: {algo}'s curve {should} (its fall: the mean curve's largest drop from a logged point to the "
                f"end, v {MARGIN:g} of the span)")
        if ant is None or ant.shape[-1] < 2 or ant_seeds is None:
            out.append(Decision(what, "ant", should == "falls", none_p(), none_p(), 0, nothing | True,
                                "no reward history", "-"))
            continue
        c, seeds = complete(ant[..., row(algo, "none"), :, :], ant_seeds, seed_axis=-2)
        even = seeds % 2 == 0
        if even.sum() < 2 or (~even).sum() < 2:
            out.append(Decision(what, "ant", should == "falls", none_p(), none_p(), 0, nothing | True,
                                f"too few runs ({len(seeds)})", "-"))
            continue
        f = fall(c, even)
        n, epochs = len(seeds), c.shape[-1]
        steps = scores.epochs["ant"]
        numbers = (f"fall from the peak to the end: {_fe(f.interval)} of the span (the estimate and the low end: the "
                   f"drop from the peak chosen on the other half, at {steps[f.on_even]:,g} env steps on even seeds, "
                   f"{steps[f.on_odd]:,g} on odd; the high end: every logged point's drop to the end, {epochs} "
                   f"points; it covers a true fall on about 97% of simulated grids, a conservative 95% interval); {n} runs"
                   if np.ndim(f.on_even) == 0 else "-")
        if should == "falls":
            spread = np.sqrt(np.mean(np.var(f.drops, axis=-1, ddof=1)))  # a run's drop's sd (pooled over simulated grids)
            out.append(Decision(what, "ant", True, f.p_falls, f.p_holds, 0, nothing, numbers,
                                cell(lambda: fall_text(n, epochs, strict, spread))))
        else:
            out.append(Decision(what, "ant", False, f.p_holds, f.p_falls, 0, nothing, numbers,
                                cell(lambda: equivalence_spread("curve", n, strict, epochs))))

    for task in ("reacher", "inverted_double_pendulum", "walker2d"):
        stack, seeds = rows(scores.final, task, [("PDDPG", "none"), ("DDPG", "none")])
        x, y = stack[..., 0, :], stack[..., 1, :]
        d = difference(x, y) if len(seeds) else None
        held, not_ = equivalent(x, y) if len(seeds) else (none_p(), none_p())
        out.append(Decision(f"PDDPG's gain over DDPG is marginal (no noise; |difference| < {MARGIN:g} of the span)",
                            task, False, held, not_, 0, nothing | (len(seeds) < 2),
                            f"difference of means {_fe(d)} of the span ({PERMUTATION_INTERVALS}; {len(seeds)} v {len(seeds)} "
                            f"runs)" if d else "no runs",
                            cell(lambda: equivalence_spread("marginal", len(seeds), strict))))

    pddpg_noises = [("PDDPG", n) for n in NOISES]  # none first
    for task, helps in (("humanoidstandup", True), ("walker2d", True), ("inverted_pendulum", False),
                        ("inverted_double_pendulum", False)):
        what = f"noise {'helps' if helps else 'does not help'} PDDPG"
        stack, seeds = rows(scores.final, task, pddpg_noises)
        even = seeds % 2 == 0
        n = len(seeds)
        if even.sum() < 2 or (~even).sum() < 2:
            out.append(Decision(what, task, helps, none_p(), none_p(), 0, nothing | True,
                                f"too few runs ({n})", "-"))
            continue
        y = stack[..., 0, :]
        if helps:
            x, on_even, on_odd = crossfit(stack[..., 1:, :], even)
            chosen = (f"best noise chosen on the other half of the seeds ({ACTION_NOISES[on_even]} on even, "
                      f"{ACTION_NOISES[on_odd]} on odd), vs none on every seed" if np.ndim(on_even) == 0 else "")
            value = noise_gain_auc(stack, even)
            pg, pl = p_values(value, noise_gain_auc(permuted(stack, rng, perms), even))
            p = stats.probability_of_improvement(x, y) if np.ndim(value) == 0 else None
            out.append(Decision(f"{what} (cross-fitted)", task, True, pg, pl, 0, nothing,
                                f"P = {_fe(p) if p else '-'} (a descriptive interval: it ignores the choice; the "
                                f"verdict is the permutation test's); permutation p = {_f(pg, 4)}; {chosen} "
                                f"({n} v {n} runs)", cell(lambda: detectable_by_simulation("noise", n, 1, strict, perms))))
        else:
            held, not_ = all_below([(stack[..., k, :], y) for k in range(1, 4)])
            gains = [difference(stack[..., k, :], y) for k in range(1, 4)]
            out.append(Decision(f"{what} (every noise's gain < {MARGIN:g} of the span)", task, False, held, not_, 0,
                                nothing, "gains over none: " + ", ".join(f"{noise} {_fe(g)}" for noise, g in
                                                                         zip(ACTION_NOISES, gains))
                                + f" of the span ({PERMUTATION_INTERVALS}; {n} v {n} runs)",
                                cell(lambda: equivalence_spread("noise", n, strict))))

    bvb = [("PDDPG", n) for n in ACTION_NOISES] + [("DDPG", n) for n in ACTION_NOISES]
    per_task, aucs, nulls, sizes = {}, [], [], []
    for task in TASKS:
        stack, seeds = rows(scores.final, task, bvb)
        even = seeds % 2 == 0
        if even.sum() < 2 or (~even).sum() < 2:
            per_task[task] = (none_p(), none_p(), None)
            continue
        value, null = best_vs_best_auc(stack, even), best_vs_best_auc(permuted(stack, rng, perms), even)
        per_task[task] = (*p_values(value, null), value)
        aucs.append(value)
        nulls.append(null)
        sizes.append(len(seeds))
    pg = np.stack([np.broadcast_to(v[0], batch_shape()) for v in per_task.values()], -1)
    pl = np.stack([np.broadcast_to(v[1], batch_shape()) for v in per_task.values()], -1)
    ahead = ", ".join(f"{t} {_f(v[2])} (p {_f(v[0], 3)})" for t, v in per_task.items() if v[2] is not None)
    out.append(Decision("PDDPG with its best noise is ahead of DDPG with its best noise on 8 of 10 tasks (best noises "
                        "cross-fitted)", "all", True, stats.at_least(pg, 8)[()], stats.at_least(pl, 3)[()], 0, nothing,
                        f"held: at least 8 tasks shown ahead, not held: at least 3 shown behind (partial "
                        f"conjunction of the tasks' permutation tests); P per task: {ahead or 'none'}",
                        # at Holm's second step: a grid ahead on 8 tasks holds "across tasks" first (a smaller p)
                        cell(lambda: detectable_by_simulation("eight", min(sizes), 10, alpha / (FAMILY_SIZE - 1),
                                                              perms)) if sizes else "-"))
    if aucs:
        value, null = np.mean(aucs, 0), np.mean(nulls, 0)
        pg, pl = p_values(value, null)
        numbers = f"P = {_f(value)} over {len(aucs)} tasks; permutation p = {_f(pg, 4)}"
    else:
        pg, pl = none_p(), none_p()
        numbers = "no task with runs of every noise"
    out.append(Decision("PDDPG with its best noise beats DDPG with its best noise, across tasks (probability of "
                        "improvement, best noises cross-fitted)", "all", True, pg, pl, 0, nothing | (not aucs), numbers,
                        cell(lambda: detectable_by_simulation("best", min(sizes), len(aucs), strict, perms))
                        if aucs else "-"))
    assert len(out) == FAMILY_SIZE, len(out)
    return out


def claims(by_group: dict, bounds: dict, perms: int = PERMS, seed: int = 0, detectables: bool = True) -> list[Claim]:
    """The paper's claims, each with its verdict and numbers (by_group: finished runs only)."""
    decisions = claim_decisions(scores_of(by_group, bounds), np.random.default_rng(seed), perms,
                                detectables=detectables)
    words, held, not_ = decide(decisions)
    out = []
    for j, (d, w) in enumerate(zip(decisions, words)):
        p = f"{_f(held[j], 4)} / {_f(not_[j], 4)}"
        out.append(Claim(d.claim + (" *" if d.directional else ""), d.task, WORDS[int(w)], d.numbers, p, d.detectable))
    return out


def claims_table(rows: list[Claim]) -> list[str]:
    return ["| claim | task | verdict | numbers | Holm p held / not held | detectable (80% power) |",
            "|---|---|---|---|---|---|",
            *(f"| {c.claim} | {c.task} | {c.verdict} | {c.numbers} | {c.p or '-'} | {c.detectable} |" for c in rows)]


# --- aggregates across tasks -----------------------------------------------------------------------

def common_tasks(by_group: dict, variants) -> list[str]:
    """The paper's tasks on which every variant has at least 2 finished runs: aggregates compare
    variants on the same tasks."""
    return [t for t in TASKS if all(len(by_group.get((t, a, n), [])) >= 2 for a, n in variants)]


def variants_of(by_group: dict) -> list[tuple[str, str]]:
    return [(a, n) for a in ("DDPG", "PDDPG") for n in NOISES if any(g[1:] == (a, n) for g in by_group)]


def aggregate(by_group: dict, bounds: dict, reps: int = stats.REPS) -> tuple[dict, list[str]]:
    """IQM over runs and tasks of each variant's normalised final score: ({variant: Estimate}, tasks)."""
    variants = variants_of(by_group)
    tasks = common_tasks(by_group, variants)
    if not tasks:
        return {}, []
    return {f"{a} {n}": stats.iqm([normalise(final(by_group[(t, a, n)]), t, bounds) for t in tasks], reps=reps)
            for a, n in variants}, tasks


def improvement(by_group: dict, bounds: dict) -> tuple[dict, list[str]]:
    """Across tasks, P(PDDPG > DDPG) of final reward history: per noise (same noise on both sides,
    every finished seed), and best noise vs best noise (cross-fitted: every seed under the noise its
    other half chose), each averaged over the tasks that have both sides."""
    out, tasks_used = {}, set()
    for noise in NOISES:
        tasks = common_tasks(by_group, [("PDDPG", noise), ("DDPG", noise)])
        if tasks:
            out[f"PDDPG vs DDPG, {noise}"] = stats.probability_of_improvement(
                [final(by_group[(t, "PDDPG", noise)]) for t in tasks],
                [final(by_group[(t, "DDPG", noise)]) for t in tasks])
            tasks_used.update(tasks)
    scores = scores_of(by_group, bounds, curve_tasks=())
    pairs = []
    for t in scores.final:
        stack, seeds = complete(scores.final[t][[row(a, n) for a in ("PDDPG", "DDPG") for n in ACTION_NOISES]],
                                scores.seeds[t])
        even = seeds % 2 == 0
        if even.sum() >= 2 and (~even).sum() >= 2:
            pairs.append((crossfit(stack[:3], even)[0], crossfit(stack[3:], even)[0]))
    if pairs:
        out["PDDPG best noise vs DDPG best noise (cross-fitted; descriptive interval)"] = stats.probability_of_improvement(
            [x for x, _ in pairs], [y for _, y in pairs])
    return out, [t for t in TASKS if t in tasks_used]


def where_computed(by_group: dict, tasks: list[str]) -> str:
    """Which device each task's runs trained on (their returns and curves: every number below comes from
    them), and where the report itself computed its statistics."""
    return "Devices: " + "; ".join(f"{t}'s runs: {trained_on([r for g, rs in by_group.items() if g[0] == t for r in rs])}"
                                   for t in tasks) + (
        f"{'; ' if tasks else ''}the statistics, permutation tests and simulations: this script (numpy) on a CPU "
        f"({platform.machine() or '?'}, {os.cpu_count()} cores).")


PAIRING = ("Seeds are paired across variants: experiments/paper.py gives seed k the same key in all 8 variants "
           "(the same initial networks and first env states), so a seed's variants differ only by algorithm and "
           "noise. The permutation tests of the cross-fitted claims use it (they shuffle variants within a seed); "
           "the Mann-Whitney tests and t intervals treat the two sides as independent, which the pairing makes "
           "conservative where seeds correlate across variants.")


def report(paths: list[str], bounds: dict, out: str | None, reps: int = stats.REPS, perms: int = PERMS,
           stopped: bool = False) -> list[str]:
    """The markdown report, and (with `out`) its two figures there; with `stopped`, a task none of whose runs
    finished is read where its grid stopped (plotting.read_stopped) and the report says so. Raises RefusedRuns
    for runs that must not be pooled."""
    unreadable: list = []
    found = find_runs(paths, unreadable)
    refuse_pooling(found)
    found, read_at = read_stopped(found) if stopped else (found, {})
    runs, missing = finished_and_missing(found)
    runs, dropped = usable_and_dropped(runs, "reward_history")
    others = sorted({r.env for r in runs + missing} - set(TASKS))
    runs = [r for r in runs if r.env in TASKS]
    by_group = groups(runs)
    done = [t for t in TASKS if any(g[0] == t for g in by_group)]
    lines = [f"# The paper's claims on MJX ({len(done)} of 10 tasks with finished runs: {', '.join(done) or 'none'})", "",
             *stopped_lines({t: s for t, s in read_at.items() if t in done})]
    if others:
        lines += [f"Not among the paper's ten tasks, left out: {', '.join(others)}.", ""]
    lines += [where_computed(by_group, done), "", PAIRING, ""]
    scores, tasks = aggregate(by_group, bounds, reps)
    lines += ["## Aggregate across tasks", "",
              f"IQM of normalised final reward history ((score - random) / (reference - random), fixed bounds), "
              f"over the runs of the tasks where every variant has finished runs: {', '.join(tasks) or 'none'}.", "",
              "| variant | IQM [95% CI] |", "|---|---|", *(f"| {v} | {e.fmt()} |" for v, e in scores.items())]
    chances, chance_tasks = improvement(by_group, bounds)
    lines += ["", "Probability of improvement across tasks (final reward history; 0.5: no difference; score "
                  f"intervals): {', '.join(chance_tasks) or 'none'}. The cross-fitted row's interval is descriptive: "
                  "it treats the chosen noises' runs as if no choice had been made (the claims below test that "
                  "comparison by permutation, which redoes the choice).", "",
              "| comparison | P [95% CI] |", "|---|---|", *(f"| {k} | {e.fmt()} |" for k, e in chances.items())]
    if out:
        os.makedirs(out, exist_ok=True)
        if scores:
            interval_figure(os.path.join(out, "aggregate_iqm.png"), scores, "IQM of normalised final reward history",
                            f"{len(tasks)} tasks, 95% stratified-bootstrap intervals")
        if chances:
            interval_figure(os.path.join(out, "probability_of_improvement.png"), chances, "P(PDDPG > DDPG)",
                            "across tasks, 95% score intervals", reference=0.5)
    rows = claims(by_group, bounds, perms) if by_group else []
    return lines + ["", "## The claims, one by one", "", FAMILY, "", *claims_table(rows), "",
                    *missing_lines(missing), *dropped_lines(dropped), *unreadable_lines(unreadable)]


FAMILY = (f"Every claim, directional (marked *) or equivalence, is one family of {FAMILY_SIZE} under Holm's method: "
          f"each has a one-sided p-value that it holds and one that it does not, both adjusted over the family, held "
          f"where the first is below {ALPHA:g}, not held where the second is; so the chance that any claim is held "
          f"wrongly, directional or equivalence, is below {ALPHA:g} on any grid. Equivalence claims are tested as "
          f"such: two one-sided tests for \"marginal\"; for \"noise does not help\" every noise's gain, and for "
          f"\"PDDPG's curve holds\" every logged point's drop to the end, must be shown below {MARGIN:g} (an "
          f"intersection-union test: no best noise or peak is chosen, so none is underestimated). \"Detectable\" is "
          f"computed by simulating the claim's own rule at Holm's first step ({ALPHA:g} / {FAMILY_SIZE}; \"ahead on 8 "
          f"of 10\" at its second, {ALPHA:g} / {FAMILY_SIZE - 1}, since wherever 8 tasks are ahead \"across tasks\" "
          f"is held first): for a directional claim the effect it finds 80% of the time at the runs it had (an unclear "
          f"verdict says the effect is below about that, or absent), as P(X > Y) and as the shift of normal runs in "
          f"sds that was simulated (ant's fall in the span's units, at the grid's own spread of a run's drop); for an "
          f"equivalence claim the spread of runs at which it is held 80% of the time with no difference at all. "
          f"Intervals beside cross-fitted P's are descriptive (they ignore the choice; the verdicts come from "
          f"permutation tests that redo it). The mean differences beside the equivalence claims carry studentized "
          f"permutation intervals (the shifts that test does not reject: 95% whatever shape both sides share; the "
          f"claims' own tests are Welch's). "
          f"Measured: experiments/results/report_calibration.md.")


def main(argv=None) -> int:
    p = guard.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("results", help="the directory holding the tasks' experiments")
    p.add_argument("--bounds", default=BOUNDS, help="per-task random and reference returns (YAML)")
    p.add_argument("--out", default=None, help="where the figures go (default: the results directory)")
    p.add_argument("--stopped", action="store_true", help="read a task none of whose runs finished (a grid stopped "
                   "by a deadline) at the last env step all its runs reached, saying so")
    args = p.parse_args(argv)
    if not os.path.isdir(args.results):
        print(f"error: {args.results!r} is not a directory", file=sys.stderr)
        return 2
    try:
        lines = report([args.results], load_bounds(args.bounds), args.out or args.results, stopped=args.stopped)
    except (MissingBounds, FileNotFoundError) as e:
        print(f"error: {e} (bounds: {args.bounds})", file=sys.stderr)
        return 2
    except (RefusedRuns, RunDirError, ConfigError) as e:  # runs not to pool; a run's config.yaml damaged or outdated
        print(f"error: {e}", file=sys.stderr)
        return 2
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())

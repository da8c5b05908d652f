"""Simulated grids for paper_report.py whose truth is known: many grids at once, as the report's own
arrays (paper_report.Scores), so that the rate at which a claim is held is measured on hundreds of
grids in seconds. tests/test_paper_report.py and experiments/report_calibration.py draw from here.

A run's level is 0.5 + effect(task, algo, noise) + sd * N(0, 1) of the span, a seed's variants
correlated by rho (they share a start). Ant's curves sit at that level and fall by fall[algo]:
  shape "flat":   level until half-way, then linearly down over the second half (a flat top);
  shape "peaked": up linearly by fall[algo] to a peak half-way, then down by as much (a tent: the
                  peak is one epoch, so a peak chosen on noisy curves misses it, and the drop from the
                  chosen epoch underestimates the fall);
  shape "rising": up linearly by fall[algo] to the end (no fall at all; the peak is the last epoch);
each epoch adding N(0, wobble) (default sd / 3). D, the true fall, is fall[algo] for "flat" and
"peaked", 0 for "rising".
"""
from __future__ import annotations


import numpy as np

import paper_report
from pddpg_jax.plotting import PAPER_TASKS


def curve_shape(shape: str, epochs: int) -> np.ndarray:
    """The mean curve's offset from its level per epoch, per unit of fall (shape as above)."""
    t = np.arange(1, epochs + 1) / epochs
    if shape == "flat":
        return -np.clip(2 * t - 1, 0, 1)
    if shape == "peaked":
        return 1 - np.abs(2 * t - 1)
    if shape == "rising":
        return t - 1.0
    raise ValueError(f"shape {shape!r}: one of flat, peaked, rising")


def true_fall(shape: str, epochs: int, size: float) -> float:
    """D: the mean curve's fall from its peak to its end."""
    c = size * curve_shape(shape, epochs)
    return float(c.max() - c[-1])


def simulated(rng, grids, seeds=10, epochs=20, sd=0.3, rho=0.3, wobble=None, effect=None, fall=None,
              shape="flat") -> paper_report.Scores:
    """Normalised Scores of `grids` grids at once (see the module's docstring)."""
    variants = paper_report.VARIANTS
    wobble = sd / 3 if wobble is None else wobble
    eff = np.array([[0.0 if effect is None else effect(t, a, n) for a, n in variants] for t in PAPER_TASKS])

    def draw():
        shared = rng.normal(size=(grids, len(PAPER_TASKS), 1, seeds))
        own = rng.normal(size=(grids, len(PAPER_TASKS), len(variants), seeds))
        return 0.5 + eff[None, :, :, None] + sd * (np.sqrt(rho) * shared + np.sqrt(1 - rho) * own)

    final, speed = draw(), draw()
    f = np.array([(fall or {}).get(a, 0.0) for a, _ in variants])
    curves = (final[:, PAPER_TASKS.index("ant"), :, :, None] + f[None, :, None, None] * curve_shape(shape, epochs)
              + rng.normal(0, wobble, (grids, len(variants), seeds, epochs)))
    every = {k: np.arange(seeds) for k in PAPER_TASKS}
    return paper_report.Scores({k: final[:, i] for i, k in enumerate(PAPER_TASKS)},
                               {k: speed[:, i] for i, k in enumerate(PAPER_TASKS)}, {"ant": curves}, every,
                               {"ant": 2000.0 * np.arange(1, epochs + 1)})


def only(tasks, scores: paper_report.Scores) -> paper_report.Scores:
    """scores restricted to some tasks (the claims on other tasks read "too few runs")."""
    return scores._replace(final={t: scores.final[t] for t in tasks}, speed={t: scores.speed[t] for t in tasks},
                           seeds={t: scores.seeds[t] for t in tasks},
                           curves={t: c for t, c in scores.curves.items() if t in tasks})


def decided(scores, seed=0, perms=paper_report.PERMS) -> dict:
    """{(claim, task): (held, not held, raw p_held)} over the grids, the claim's name cut at " ("."""
    decisions = paper_report.claim_decisions(scores, np.random.default_rng(seed), perms=perms, detectables=False)
    words, _, _ = paper_report.decide(decisions)
    return {(d.claim.split(" (")[0], d.task): (w == 1, w == -1, np.asarray(d.p_held)) for d, w in zip(decisions, words)}


def allowance(rate: float, grids: int) -> float:
    """Three Monte-Carlo sds of a rate measured on `grids` grids."""
    return 3 * np.sqrt(rate * (1 - rate) / grids)


EQUIVALENCE = (("PDDPG's gain over DDPG is marginal", "reacher"),
               ("PDDPG's gain over DDPG is marginal", "inverted_double_pendulum"),
               ("PDDPG's gain over DDPG is marginal", "walker2d"),
               ("noise does not help PDDPG", "inverted_pendulum"),
               ("noise does not help PDDPG", "inverted_double_pendulum"),
               ("ant: PDDPG's curve holds", "ant"))
EQUIVALENCE_TASKS = ["reacher", "inverted_double_pendulum", "walker2d", "inverted_pendulum", "ant"]


def at_the_margins(one_noise: bool = False):
    """effect(task, algo, noise) putting every equivalence claim at its null boundary: PDDPG MARGIN
    above DDPG (no noise) on reacher, inverted_double_pendulum and walker2d; on the pendulums every
    noise (one_noise: adaptive alone) MARGIN above none."""
    m = paper_report.MARGIN

    def effect(t, a, n):
        marginal = a == "PDDPG" and n == "none" and t in ("reacher", "inverted_double_pendulum", "walker2d")
        noisy = a == "PDDPG" and t in ("inverted_pendulum", "inverted_double_pendulum") and (
            n == "adaptive" if one_noise else n != "none")
        # on inverted_double_pendulum both at once: PDDPG none MARGIN above DDPG none, and its noises MARGIN above it
        return m * marginal + m * noisy + m * (noisy and t == "inverted_double_pendulum")
    return effect


# --- reading a "detectable" cell back (the calibration and the tests simulate it) --------------------

def shift_of(text: str) -> float:
    """The shift, in sds of a run, that a cell "P(X > Y) >= ... (a shift of S sd) ..." states."""
    return float(text.split("a shift of ")[1].split(" sd")[0])


def fall_of(text: str) -> tuple[float, float]:
    """(the fall, a run's drop's spread) that ant's "falls" cell states, in the span's units."""
    return float(text.split("a fall of ")[1].split()[0]), float(text.split("drop spreads ")[1].split()[0])


def spread_of(text: str) -> float:
    """The spread of runs an equivalence claim's cell states, in the span's units."""
    return float(text.split("spread <= ")[1].split()[0])


def share_of(text: str) -> float:
    """The share of grids held that "ahead on 8 of 10"'s cell states, when no shift reaches 80%."""
    return float(text.split("held on ")[1].split("%")[0]) / 100

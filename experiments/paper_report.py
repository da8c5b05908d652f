"""Across the paper's tasks: aggregate scores and the paper's claims, each held / not held / unclear.

    python experiments/paper_report.py experiments/results/paper [--bounds FILE] [--out DIR] > claims.md

Reads every run directory below the given directory (experiments/paper.py's per-task experiments).
Only finished runs count (last logged env step at the config's train.total_steps); the others are
listed as missing. Only the paper's ten tasks count (plot.PAPER_TASKS); any other env (the toy
`fast`) is named and left out.

Scores. A run's score is its final reward history (baselines' mean return of its last 100 training
episodes); "speed" is the mean of its reward history over all logged epochs (the area under its
curve). Normalised scores are (score - random) / (reference - random) with fixed per-task bounds
from --bounds (default experiments/results/paper/bounds.yaml: a uniform-random policy's return
measured by experiments/random_returns.py, and a fixed reference return with its source), never
from the runs; a task without bounds is an error. MARGIN (0.1) is a tenth of that span.

Seeds. A claim that picks something (a best noise, a peak epoch) picks it on the selection seeds
(even seeds) and tests it on the test seeds (odd seeds): plot.split_seeds. Claims that pick nothing
use every finished seed.

Verdicts, all from 95% stratified-bootstrap intervals (pddpg_jax.stats; expanded percentiles):
- "X beats Y" (learns faster, noise helps, ahead): held when the interval of P(X > Y), the
  probability that a run of X scores higher than a run of Y, lies above 0.5; not held when it lies
  below 0.5; unclear otherwise.
- "no clear difference" (marginal gain): an equivalence test on the mean difference of normalised
  final scores: held when its interval lies inside (-MARGIN, MARGIN), not held when it lies wholly
  outside, unclear otherwise. Absence of evidence is never evidence of absence.
- "noise does not help": held when the interval of the gain (best noise minus none, normalised) lies
  below +MARGIN, not held when it lies above it, unclear otherwise.
- ant "curve falls / holds": per test run, the drop from the peak epoch (the epoch where the
  selection runs' mean reward history is highest) to the final epoch, normalised; it falls when the
  interval of the mean drop lies above MARGIN, holds when it lies below, unclear otherwise (a
  difference of returns over a positive span: negative returns work as well as positive ones).
- "8 of 10": per task, PDDPG with its best noise vs DDPG with its best noise (each chosen among
  gaussian, ou and adaptive on its own selection seeds, compared on the test seeds): like with like.
  Held when >= 8 tasks are held, not held when fewer than 8 could still be, unclear otherwise; a task
  with too few runs is unclear.
Too few runs (fewer than 2 on a side) give no interval: unclear.
"""
from __future__ import annotations

from pddpg_jax.commands import guard  # first: a bad environment (MUJOCO_GL) is one line, not a traceback

import argparse
import os
import sys
from typing import NamedTuple

import numpy as np
import yaml

from pddpg_jax import stats
from pddpg_jax.plot import (NOISES, PAPER_TASKS, best_noise, curve, final, find_runs,
                            finished_and_missing, groups, interval_figure, missing_lines, split_seeds)

BOUNDS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "results", "paper", "bounds.yaml")
MARGIN = 0.1  # a tenth of a task's random-to-reference span: what "marginal" and "falls" are measured against
TASKS = PAPER_TASKS


class MissingBounds(ValueError):
    pass


class Claim(NamedTuple):
    claim: str
    task: str
    verdict: str   # held | not held | unclear
    numbers: str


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


# --- verdicts (pure functions of an estimate) -------------------------------------------------------

def beats(p: stats.Estimate) -> str:
    """'X beats Y' from the interval of P(X > Y)."""
    return "held" if p.low > 0.5 else "not held" if p.high < 0.5 else "unclear"


def within_margin(d: stats.Estimate, margin: float = MARGIN) -> str:
    """'no clear difference' from the interval of a normalised difference: an equivalence test."""
    if -margin < d.low and d.high < margin:
        return "held"
    return "not held" if d.low >= margin or d.high <= -margin else "unclear"


def below_margin(d: stats.Estimate, margin: float = MARGIN) -> str:
    """'at most a marginal gain' from the interval of a normalised gain."""
    return "held" if d.high < margin else "not held" if d.low >= margin else "unclear"


def enough(*samples) -> bool:
    return all(np.isfinite(s).sum() >= 2 for s in samples)


def compare(x, y, reps: int) -> tuple[str, str]:
    """(verdict, numbers) for 'runs x beat runs y'."""
    if not enough(x, y):
        return "unclear", f"too few runs ({np.isfinite(x).sum()} vs {np.isfinite(y).sum()})"
    p = stats.probability_of_improvement(x, y, reps=reps)
    return beats(p), f"P = {p.fmt()}; means {np.nanmean(x):.1f} vs {np.nanmean(y):.1f} ({len(x)} vs {len(y)} runs)"


def gain(x, y, task: str, bounds: dict, reps: int) -> stats.Estimate | None:
    """The normalised mean difference x - y with its interval; None with too few runs."""
    if not enough(x, y):
        return None
    return stats.mean_difference(normalise(x, task, bounds), normalise(y, task, bounds), reps=reps)


def drop_from_peak(runs, task: str, bounds: dict, reps: int) -> tuple[stats.Estimate | None, str]:
    """The mean normalised drop of the test runs' reward history from the peak epoch (chosen on the
    selection runs' mean curve) to their final epoch."""
    selection, test = split_seeds(runs)
    if len(selection) < 1 or len(test) < 2:
        return None, f"too few runs ({len(selection)} selection, {len(test)} test)"
    epochs, values = curve(selection, "reward_history")
    test_epochs, test_values = curve(test, "reward_history")
    if not len(epochs) or not len(test_epochs):
        return None, "no reward history"
    peak = epochs[np.argmax(values.mean(0))]
    if peak not in test_epochs:
        return None, f"the test runs did not log epoch {peak}"
    at_peak, at_end = test_values[:, list(test_epochs).index(peak)], test_values[:, -1]
    d = stats.mean(normalise(at_peak, task, bounds) - normalise(at_end, task, bounds), reps=reps)
    return d, (f"drop {d.fmt()} of the span from peak epoch {peak:g} (selection seeds) to the end; test runs "
               f"{np.mean(at_peak):.1f} -> {np.mean(at_end):.1f} ({len(test)} runs)")


# --- the claims ------------------------------------------------------------------------------------

def claims(by_group: dict, bounds: dict, reps: int = stats.REPS) -> list[Claim]:
    """The paper's claims, each with its verdict and numbers (by_group: finished runs only)."""
    get = lambda task, algo, noise: by_group.get((task, algo, noise), [])
    out = []

    for task in ("halfcheetah", "humanoidstandup", "hopper", "ant"):
        out.append(Claim("PDDPG learns faster than DDPG (no noise; mean reward history over epochs)", task,
                         *compare(speed(get(task, "PDDPG", "none")), speed(get(task, "DDPG", "none")), reps)))

    for algo, should in (("DDPG", "falls"), ("PDDPG", "holds")):
        d, numbers = drop_from_peak(get("ant", algo, "none"), "ant", bounds, reps)
        holds = "unclear" if d is None else below_margin(d)  # holds: the drop's interval lies below the margin
        word = holds if should == "holds" else {"held": "not held", "not held": "held"}.get(holds, "unclear")
        out.append(Claim(f"ant: {algo}'s curve {should} (falls: drop from peak > {MARGIN:g} of the span)", "ant",
                         word, numbers))

    for task in ("reacher", "inverted_double_pendulum", "walker2d"):
        x, y = final(get(task, "PDDPG", "none")), final(get(task, "DDPG", "none"))
        d = gain(x, y, task, bounds, reps)
        out.append(Claim(f"PDDPG's gain over DDPG is marginal (no noise; |difference| < {MARGIN:g} of the span)", task,
                         *(("unclear", "too few runs") if d is None else
                           (within_margin(d), f"difference {d.fmt()} of the span; means {np.nanmean(x):.1f} vs "
                                              f"{np.nanmean(y):.1f}"))))

    for task, helps in (("humanoidstandup", True), ("walker2d", True), ("inverted_pendulum", False),
                        ("inverted_double_pendulum", False)):
        noise = best_noise(by_group, task)
        what = f"noise {'helps' if helps else 'does not help'} PDDPG"
        if noise is None:
            out.append(Claim(what, task, "unclear", "no runs with noise"))
            continue
        x, y = final(split_seeds(get(task, "PDDPG", noise))[1]), final(split_seeds(get(task, "PDDPG", "none"))[1])
        chosen = f"its best noise, {noise}, chosen on even seeds; vs none, both on odd seeds"
        if helps:
            word, numbers = compare(x, y, reps)
            out.append(Claim(f"{what} ({chosen})", task, word, numbers))
        else:
            d = gain(x, y, task, bounds, reps)
            out.append(Claim(f"{what} (gain < {MARGIN:g} of the span; {chosen})", task,
                             *(("unclear", "too few runs") if d is None else
                               (below_margin(d), f"gain {d.fmt()} of the span; means {np.nanmean(x):.1f} vs "
                                                 f"{np.nanmean(y):.1f}"))))

    ahead = {task: best_vs_best(by_group, task, reps) for task in TASKS}
    held = sum(w == "held" for w, _ in ahead.values())
    unclear = sum(w == "unclear" for w, _ in ahead.values())
    word = "held" if held >= 8 else "not held" if held + unclear < 8 else "unclear"
    out.append(Claim("PDDPG with its best noise is ahead of DDPG with its best noise on 8 of 10 tasks (each noise "
                     "chosen on even seeds, compared on odd seeds)", "all", word,
                     f"ahead on {held}, unclear on {unclear}: " + ", ".join(f"{t} {w}" for t, (w, _) in ahead.items())))
    return out


def best_vs_best(by_group: dict, task: str, reps: int) -> tuple[str, str]:
    """PDDPG under its best noise vs DDPG under its best noise, on the test seeds."""
    pn, dn = best_noise(by_group, task, "PDDPG"), best_noise(by_group, task, "DDPG")
    if pn is None or dn is None:
        return "unclear", "no runs with noise"
    x = final(split_seeds(by_group[(task, "PDDPG", pn)])[1])
    y = final(split_seeds(by_group[(task, "DDPG", dn)])[1])
    word, numbers = compare(x, y, reps)
    return word, f"PDDPG+{pn} vs DDPG+{dn}: {numbers}"


def claims_table(rows: list[Claim]) -> list[str]:
    return ["| claim | task | verdict | numbers |", "|---|---|---|---|",
            *(f"| {c.claim} | {c.task} | {c.verdict} | {c.numbers} |" for c in rows)]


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


def improvement(by_group: dict, reps: int = stats.REPS) -> tuple[dict, list[str]]:
    """Across tasks, P(PDDPG > DDPG) of final reward history: per noise (same noise on both sides,
    every finished seed), and best noise vs best noise (test seeds), each averaged over the tasks
    that have both sides."""
    out, tasks_used = {}, set()
    for noise in NOISES:
        tasks = common_tasks(by_group, [("PDDPG", noise), ("DDPG", noise)])
        if tasks:
            out[f"PDDPG vs DDPG, {noise}"] = stats.probability_of_improvement(
                [final(by_group[(t, "PDDPG", noise)]) for t in tasks], [final(by_group[(t, "DDPG", noise)]) for t in tasks],
                reps=reps)
            tasks_used.update(tasks)
    pairs = []
    for t in TASKS:
        pn, dn = best_noise(by_group, t, "PDDPG"), best_noise(by_group, t, "DDPG")
        if pn and dn:
            x, y = final(split_seeds(by_group[(t, "PDDPG", pn)])[1]), final(split_seeds(by_group[(t, "DDPG", dn)])[1])
            if enough(x, y):
                pairs.append((x, y))
    if pairs:
        out["PDDPG best noise vs DDPG best noise (test seeds)"] = stats.probability_of_improvement(
            [x for x, _ in pairs], [y for _, y in pairs], reps=reps)
    return out, [t for t in TASKS if t in tasks_used]


def report(paths: list[str], bounds: dict, out: str | None, reps: int = stats.REPS) -> list[str]:
    """The markdown report, and (with `out`) its two figures there."""
    runs, missing = finished_and_missing(find_runs(paths))
    others = sorted({r.env for r in runs + missing} - set(TASKS))
    runs = [r for r in runs if r.env in TASKS]
    by_group = groups(runs)
    done = [t for t in TASKS if any(g[0] == t for g in by_group)]
    lines = [f"# The paper's claims on MJX ({len(done)} of 10 tasks with finished runs: {', '.join(done) or 'none'})", ""]
    if others:
        lines += [f"Not among the paper's ten tasks, left out: {', '.join(others)}.", ""]
    scores, tasks = aggregate(by_group, bounds, reps)
    lines += ["## Aggregate across tasks", "",
              f"IQM of normalised final reward history ((score - random) / (reference - random), fixed bounds), "
              f"over the runs of the tasks where every variant has finished runs: {', '.join(tasks) or 'none'}.", "",
              "| variant | IQM [95% CI] |", "|---|---|", *(f"| {v} | {e.fmt()} |" for v, e in scores.items())]
    chances, chance_tasks = improvement(by_group, reps)
    lines += ["", "Probability of improvement across tasks (final reward history; 0.5: no difference): "
                  f"{', '.join(chance_tasks) or 'none'}.", "",
              "| comparison | P [95% CI] |", "|---|---|", *(f"| {k} | {e.fmt()} |" for k, e in chances.items())]
    if out:
        os.makedirs(out, exist_ok=True)
        if scores:
            interval_figure(os.path.join(out, "aggregate_iqm.png"), scores, "IQM of normalised final reward history",
                            f"{len(tasks)} tasks, 95% stratified-bootstrap intervals")
        if chances:
            interval_figure(os.path.join(out, "probability_of_improvement.png"), chances, "P(PDDPG > DDPG)",
                            "across tasks, 95% stratified-bootstrap intervals", reference=0.5)
    return lines + ["", "## The claims, one by one", "", *claims_table(claims(by_group, bounds, reps)), "",
                    *missing_lines(missing)]


def main(argv=None) -> int:
    p = guard.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("results", help="the directory holding the tasks' experiments")
    p.add_argument("--bounds", default=BOUNDS, help="per-task random and reference returns (YAML)")
    p.add_argument("--out", default=None, help="where the figures go (default: the results directory)")
    args = p.parse_args(argv)
    if not os.path.isdir(args.results):
        print(f"error: {args.results!r} is not a directory", file=sys.stderr)
        return 2
    try:
        lines = report([args.results], load_bounds(args.bounds), args.out or args.results)
    except (MissingBounds, FileNotFoundError) as e:
        print(f"error: {e} (bounds: {args.bounds})", file=sys.stderr)
        return 2
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())

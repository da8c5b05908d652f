"""The laptop study's claims: on gymnax's classic tasks, does parameter noise explore where action
noise fails, and does PER change it? Each claim held / not held / unclear.

    python experiments/paper.py env=gymnax/Pendulum-v1 preset=mjx --seeds 10 --out experiments/results/laptop/pendulum
    python experiments/laptop_report.py experiments/results/laptop [--out FILE]

Reads the run directories below the given ones (experiments/paper.py's layout: the 8 variants x seeds
of a task, seed k of every variant the same start). A run's score is its final eval return (the
deterministic policy, `train.num_eval_envs` episodes), the number a user of these tasks reads. Per task:
- "<algo>: parameter noise beats <gaussian|ou>": P(adaptive's score > the action noise's), tested by
  exact one-sided Mann-Whitney rank tests (DDPG's runs and PDDPG's apart);
- "<noise>: PER changes the score": PDDPG against DDPG with that noise, two-sided (twice the smaller
  one-sided p).
All of a report's claims are one family under Holm's method: a claim is held where its adjusted p is
below ALPHA; a directional claim is not held where the opposite direction's adjusted p is; anything
else is unclear ("unclear" is never "held"). Each task's table also gives, per variant, the seeds
that solved it (final eval return at or above SOLVED) and the median of the scores with its 95%
order-statistic interval (pddpg_jax.stats.median: it covers on bimodal returns, solved or not, where a
mean's t interval does not), then their mean. Too few runs give no test: unclear. Runs are refused in one
line (exit 2) when they must not be pooled (plotting.pooling_refusal); a finished run without an eval
return, or whose eval return went NaN, is listed as dropped.
"""
from __future__ import annotations

from pddpg_jax import guard  # first: a bad environment (MUJOCO_GL) is one line, not a traceback

import argparse
import os
import sys

import numpy as np

from pddpg_jax import stats

import report as report_file  # experiments/report.py (`report` here is this script's own)
from pddpg_jax.plotting import (NOISES, RefusedRuns, dropped_lines, final, find_runs, finished_and_missing,
                                missing_lines, refuse_pooling, trained_on, unreadable_lines, usable_and_dropped)

ALPHA = 0.05
# A run "solved" its task at this final eval return: gym's own thresholds where it has one
# (MountainCarContinuous-v0: 90), Pendulum's usual bar (a swung-up, held pendulum scores above about -200
# over 200 steps; -400 leaves room for a slow swing-up).
SOLVED = {"gymnax/MountainCarContinuous-v0": 90.0, "gymnax/Pendulum-v1": -400.0}
ALGOS = ("DDPG", "PDDPG")


def claims_of(env: str, scores: dict) -> list[tuple[str, bool, np.ndarray, np.ndarray]]:
    """(claim, directional, p that it holds, p that it does not) for one task; scores[(algo, noise)]
    holds the runs' final scores."""
    out = []
    for algo in ALGOS:
        for other in ("gaussian", "ou"):
            x, y = scores.get((algo, "adaptive"), []), scores.get((algo, other), [])
            p_yes, p_no = stats.mann_whitney(x, y) if len(x) > 1 and len(y) > 1 else (1.0, 1.0)
            out.append((f"{env}, {algo}: parameter noise beats {other}", True, p_yes, p_no))
    for noise in NOISES:
        x, y = scores.get(("PDDPG", noise), []), scores.get(("DDPG", noise), [])
        greater, less = stats.mann_whitney(x, y) if len(x) > 1 and len(y) > 1 else (1.0, 1.0)
        out.append((f"{env}, {noise}: PER changes the score", False, min(1.0, 2 * min(greater, less)), 1.0))
    return out


def verdicts(claims: list[tuple[str, bool, float, float]]) -> list[tuple[str, str, float]]:
    """(claim, held | not held | unclear, Holm-adjusted p that it holds), the claims one family."""
    if not claims:
        return []
    adjusted = stats.holm([float(c[2]) for c in claims])
    against = stats.holm([float(c[3]) for c in claims])
    out = []
    for (name, directional, _, _), p, q in zip(claims, adjusted, against):
        verdict = "held" if p < ALPHA else ("not held" if directional and q < ALPHA else "unclear")
        out.append((name, verdict, float(p)))
    return out


def report(paths: list[str]) -> list[str]:
    """The report's lines. Raises RefusedRuns for runs that must not be pooled."""
    unreadable: list = []
    found = find_runs(paths, unreadable)
    refuse_pooling(found)
    runs, missing = finished_and_missing(found)
    runs, dropped = usable_and_dropped(runs, "eval_return")  # no eval rows, or diverged: listed, not scored
    envs = sorted({r.env for r in runs})
    lines, claims = [trained_on(runs + missing), ""], []
    for env in envs:
        scores = {}
        for run in (r for r in runs if r.env == env):
            scores.setdefault((run.algo, run.noise), []).append(float(final([run], "eval_return")[0]))
        scores = {k: np.asarray(v)[np.isfinite(v)] for k, v in scores.items()}
        solved = SOLVED.get(env)
        lines += [f"## {env}", "", f"Final eval return per variant; solved: a final eval return >= {solved}." if solved
                  is not None else "Final eval return per variant (no solved threshold known for this task).", "",
                  "| algorithm | noise | seeds | solved | median [95% CI] | mean | min | max |",
                  "|---|---|---|---|---|---|---|---|"]
        for algo in ALGOS:
            for noise in NOISES:
                x = scores.get((algo, noise), np.zeros(0))
                if not len(x):
                    continue
                ok = "-" if solved is None else f"{int(np.sum(x >= solved))} of {len(x)}"
                lines.append(f"| {algo} | {noise} | {len(x)} | {ok} | {stats.median(x)} | {x.mean():.1f} | {x.min():.1f} | "
                             f"{x.max():.1f} |")
        lines.append("")
        claims += claims_of(env, scores)
    lines += ["## Claims", "", f"One family of {len(claims)} claims under Holm's method (alpha {ALPHA}): held where the "
              "adjusted p that the claim holds is below alpha; a directional claim is not held where the adjusted p "
              "of the opposite direction is; else unclear. Exact Mann-Whitney tests of the final eval returns; "
              "seed k of every variant starts alike (the same key), which these tests do not use.", "",
              "| claim | verdict | Holm-adjusted p |", "|---|---|---|"]
    lines += [f"| {name} | {verdict} | {p:.3g} |" for name, verdict, p in verdicts(claims)]
    return lines + ["", *missing_lines(missing), *dropped_lines(dropped), *unreadable_lines(unreadable)]


def main(argv=None) -> int:
    p = guard.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("paths", nargs="+", help="experiment directories (experiments/paper.py --out)")
    p.add_argument("--out", default=None, help="also write the report here")
    args = p.parse_args(argv)
    not_there = [path for path in args.paths if not os.path.isdir(path)]
    if not_there:
        print(f"error: {not_there[0]!r} is not a directory (give the experiment directories experiments/paper.py "
              f"--out wrote)", file=sys.stderr)
        return 2
    try:
        lines = report(args.paths)
    except RefusedRuns as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    report_file.write(args.out, lines)
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())

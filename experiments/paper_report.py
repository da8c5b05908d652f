"""Across the paper's tasks: an aggregate score and the paper's claims, each held / not held / unclear.

    python experiments/paper_report.py experiments/results/paper > experiments/results/paper/claims.md

Reads every run directory below the given directory (experiments/paper.py's per-task experiments).
A run's score is its final reward history (the mean return of its last 100 training episodes);
"speed" is the mean of its reward history over all logged epochs (the area under the curve). The
aggregate is the interquartile mean over runs and tasks of min-max normalised scores (per task,
0 = the lowest final score of any run of that task, 1 = the highest), with 95% stratified-bootstrap
intervals. A comparison "X beats Y" holds when the probability of improvement's 95% interval lies
above 0.5, fails when it lies below 0.5, and is unclear otherwise; a task with no runs is unclear.
"""
from __future__ import annotations

import pddpg_jax.commands.guard  # noqa: F401  first: a bad environment (MUJOCO_GL) is one line, not a traceback

import os
import sys

import numpy as np

from pddpg_jax import stats
from pddpg_jax.plot import best_noise, final, find_runs, groups

TASKS = ("halfcheetah", "hopper", "walker2d", "ant", "reacher", "inverted_pendulum", "inverted_double_pendulum",
         "humanoidstandup", "humanoid", "swimmer")


def history(run) -> list[float]:
    """A run's logged reward history, epoch by epoch (rows before the first finished episode have none)."""
    return [r["reward_history"] for r in run.rows if r.get("reward_history") is not None]


def speed(runs) -> np.ndarray:
    return np.asarray([np.mean(history(run) or [np.nan]) for run in runs])


def verdict(x, y) -> tuple[str, str]:
    """('held' | 'not held' | 'unclear', the numbers) for 'x beats y' (arrays of run scores)."""
    x, y = x[np.isfinite(x)], y[np.isfinite(y)]
    if len(x) < 2 or len(y) < 2:
        return "unclear", "too few runs"
    p = stats.probability_of_improvement(x, y)
    word = "held" if p.low > 0.5 else "not held" if p.high < 0.5 else "unclear"
    return word, f"P = {p.value:.2f} [{p.low:.2f}, {p.high:.2f}]; means {np.mean(x):.1f} vs {np.mean(y):.1f}"


def claims(by_group) -> list[str]:
    get = lambda task, algo, noise: by_group.get((task, algo, noise), [])
    lines = ["| claim | task | verdict | numbers |", "|---|---|---|---|"]

    def row(claim, task, word, numbers):
        lines.append(f"| {claim} | {task} | {word} | {numbers} |")

    for task in ("halfcheetah", "humanoidstandup", "hopper", "ant"):
        row("PDDPG learns faster than DDPG (no noise; mean reward history over epochs)", task,
            *verdict(speed(get(task, "PDDPG", "none")), speed(get(task, "DDPG", "none"))))
    for algo, should in (("DDPG", "falls"), ("PDDPG", "holds")):
        runs = get("ant", algo, "none")
        if not runs:
            row(f"ant: {algo}'s curve {should}", "ant", "unclear", "no runs")
            continue
        peak = np.mean([max(history(run)) for run in runs])
        end = np.nanmean(final(runs, "reward_history"))
        falls = end < 0.9 * peak
        word = "held" if falls == (should == "falls") else "not held"
        row(f"ant: {algo}'s curve {should} (final below 90% of peak = falls)", "ant", word,
            f"final {end:.1f}, peak {peak:.1f} (means over {len(runs)} seeds)")
    for task in ("reacher", "inverted_double_pendulum", "walker2d"):
        x, y = final(get(task, "PDDPG", "none"), "reward_history"), final(get(task, "DDPG", "none"), "reward_history")
        word, numbers = verdict(x, y)
        marginal = {"unclear": "held", "held": "not held (a clear gain)", "not held": "not held (a loss)"}[word]
        row("PDDPG's gain over DDPG is marginal (no clear difference either way)", task,
            marginal if numbers != "too few runs" else "unclear", numbers)
    for task, helps in (("humanoidstandup", True), ("walker2d", True), ("inverted_pendulum", False),
                        ("inverted_double_pendulum", False)):
        noise = best_noise(by_group, task)
        if noise is None:
            row(f"noise {'helps' if helps else 'does not help'} PDDPG", task, "unclear", "no runs")
            continue
        word, numbers = verdict(final(get(task, "PDDPG", noise), "reward_history"),
                                final(get(task, "PDDPG", "none"), "reward_history"))
        if not helps:
            word = {"held": "not held", "not held": "held", "unclear": "held"}[word] if numbers != "too few runs" else word
        row(f"noise {'helps' if helps else 'does not help'} PDDPG (its best noise, {noise}, vs none)", task, word, numbers)
    ahead = {}
    for task in TASKS:
        noise = best_noise(by_group, task)
        ahead[task] = verdict(final(get(task, "PDDPG", noise), "reward_history"),
                              final(get(task, "DDPG", "none"), "reward_history")) if noise else ("unclear", "no runs")
    count = sum(word == "held" for word, _ in ahead.values())
    unclear = sum(word == "unclear" for word, _ in ahead.values())
    word = "held" if count >= 8 else "not held" if count + unclear < 8 else "unclear"
    row("PDDPG with its best noise is ahead of DDPG on 8 of 10 tasks", "all", word,
        f"ahead on {count}, unclear on {unclear}: " + ", ".join(f"{t} {w}" for t, (w, _) in ahead.items()))
    return lines


def aggregate(by_group) -> list[str]:
    variants = sorted({(algo, noise) for _, algo, noise in by_group})
    tasks = sorted({task for task, _, _ in by_group})
    bounds = {}  # per task: the lowest and highest final score of any of its runs
    for task in tasks:
        everything = np.concatenate([final(runs, "reward_history") for (t, _, _), runs in by_group.items() if t == task])
        bounds[task] = np.nanmin(everything), np.nanmax(everything)
    lines = ["| variant | tasks | IQM of normalised final reward history [95% CI] |", "|---|---|---|"]
    for algo, noise in variants:
        columns = []
        for task in tasks:
            (low, high), runs = bounds[task], by_group.get((task, algo, noise))
            if runs and high > low:
                columns.append((final(runs, "reward_history") - low) / (high - low))
        seeds = min((len(c) for c in columns), default=0)
        if seeds < 2:
            lines.append(f"| {algo} {noise} | {len(columns)} | too few runs |")
            continue
        scores = np.stack([c[:seeds] for c in columns], axis=1)  # (runs, tasks)
        lines.append(f"| {algo} {noise} | {len(columns)} | {stats.iqm(scores)} |")
    return lines


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv in (["-h"], ["--help"]):
        print(f"usage: python experiments/paper_report.py RESULTS_DIR\n\n{__doc__}")
        return 0
    if len(argv) != 1 or not os.path.isdir(argv[0]):
        print("error: usage: python experiments/paper_report.py RESULTS_DIR (an existing directory)", file=sys.stderr)
        return 2
    by_group = groups(find_runs(argv))
    done = sorted({task for task, _, _ in by_group})
    print("\n".join([f"# The paper's claims on MJX ({len(done)} of 10 tasks with runs: {', '.join(done) or 'none'})", "",
                     "## Aggregate across tasks", "", *aggregate(by_group), "", "## The claims, one by one", "",
                     *claims(by_group)]))
    return 0


if __name__ == "__main__":
    sys.exit(main())

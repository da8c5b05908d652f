"""Our defaults on DM Control tasks beside MuJoCo Playground's published Brax SAC and PPO, at equal env steps.

    python experiments/dmc_report.py gpu_out/dmc --out experiments/results/dmc.md
    python experiments/dmc_report.py experiments/results/dmc --peers experiments/results/dmc/peers/*/*/curves.jsonl \
        --out experiments/results/dmc.md   # with Brax's SAC and PPO measured (gpu_suite.sh part dmc_peers)

Reads <dir>/<task>/sweep.csv (experiments/sweep.py env=dmc/<task> --seeds N: gpu_suite.sh's part `dmc`), one
row per seed and evaluation: the deterministic policy's mean return over `train.num_eval_envs` episodes.
Per task: our median eval return over the seeds [95% order-statistic interval, pddpg_jax.stats.median:
it covers on skewed and bimodal returns (a seed that fails), where a mean's t interval covers 82-89% at
5-10 seeds (experiments/results/report_calibration.md); below 6 seeds it is the range, its coverage
noted] and their mean, at the last evaluation
(the env steps reached; env steps count every env of a run, as Brax's num_timesteps does), beside
Playground's Brax SAC and PPO (1) at those env steps, read off their published curve (linear between
published points; '-' outside them) and (2) at their published budget. Then every evaluation of ours:
the eval return against env steps.

With `--peers` (bench_peers.py's curves.jsonl of Brax's SAC and PPO run on the tasks with Playground's
configs, budget set to our env steps), a table first puts ours beside them as measured: each peer's seeds
at their last evaluation, ours at our last evaluation within SAC's env steps. Every seed left out of a
number is listed with why (a peer's seed stopped short of its budget, one of ours whose eval return is NaN).

PUBLISHED holds only what names its source. On the machine this was written on, Playground's own files
(the playground 0.2.0 package: mujoco_playground/config/dm_control_suite_params.py) give the budgets of
its tuned Brax configs, not returns; the returns are in the paper (Zakka et al. 2025, arXiv 2502.08844,
its DM Control Suite training curves), which was not. Where a return is missing the table says so: fill
`points` with (env steps, return) pairs read off a named source, never with guesses.
"""
from __future__ import annotations

from pddpg_jax import guard  # first: a bad environment (MUJOCO_GL) is one line, not a traceback

import argparse
import csv
import json
import os
import sys
from typing import NamedTuple

import numpy as np

from pddpg_jax import stats

import bench_peers  # the writer of the peers' curves.jsonl
import report as report_file  # experiments/report.py (`report` here is this script's own)

CONFIGS = "mujoco_playground/config/dm_control_suite_params.py (playground 0.2.0)"


class Published(NamedTuple):
    budget: int                                  # env steps of the published run
    budget_source: str
    points: tuple[tuple[float, float], ...] = ()  # (env steps, eval return) off a published curve or table
    points_source: str = ""


# Budgets: brax_sac_config's num_timesteps (5M; 10M for CheetahRun and Hopper*) and brax_ppo_config's (60M; no
# override for these three tasks).
PUBLISHED = {
    "cheetah_run": {"SAC": Published(10_000_000, f"brax_sac_config, {CONFIGS}"),
                    "PPO": Published(60_000_000, f"brax_ppo_config, {CONFIGS}")},
    "walker_walk": {"SAC": Published(5_000_000, f"brax_sac_config, {CONFIGS}"),
                    "PPO": Published(60_000_000, f"brax_ppo_config, {CONFIGS}")},
    "hopper_hop": {"SAC": Published(10_000_000, f"brax_sac_config, {CONFIGS}"),
                   "PPO": Published(60_000_000, f"brax_ppo_config, {CONFIGS}")},
}
MISSING = "n/a (no source here)"


def load(path: str) -> list[dict]:
    """sweep.csv's rows, with env_steps as int and the returns as floats."""
    with open(path, newline="") as f:
        return [{**r, "env_steps": int(r["env_steps"]), "wall_time": float(r["wall_time"]),
                 "eval_return": float(r["eval_return"])} for r in csv.DictReader(f)]


def curve(rows: list[dict]) -> list[tuple[int, float, np.ndarray]]:
    """(env steps, wall-clock s, every seed's eval return) per evaluation, in order of env steps (a NaN
    return, a diverged seed, is left out of the interval there and listed by dropped_lines)."""
    steps = sorted({r["env_steps"] for r in rows})
    return [(s, max(r["wall_time"] for r in rows if r["env_steps"] == s),
             np.array([r["eval_return"] for r in rows if r["env_steps"] == s])) for s in steps]


def published_at(p: Published, steps: float) -> float | None:
    """The published return at `steps` env steps: linear between the two published points around it;
    None outside them or without points."""
    if not p.points:
        return None
    xs, ys = zip(*sorted(p.points))
    if not xs[0] <= steps <= xs[-1]:
        return None
    return float(np.interp(steps, xs, ys))


def _cell(value: float | None) -> str:
    return MISSING if value is None else f"{value:.1f}"


def table(curves: dict[str, list], published: dict = PUBLISHED) -> list[str]:
    """The comparison: a row per task, ours at the env steps reached beside SAC and PPO there and at their budgets."""
    lines = ["| task | env steps (ours) | seeds | ours: eval return, median [95% CI]; mean | untrained | "
             "SAC at our env steps | "
             "SAC at its budget | PPO at our env steps | PPO at its budget |", "|---" * 9 + "|"]
    for task, points in curves.items():
        steps, _, final = points[-1]
        untrained = [r for s, _, r in points if s == 0]
        cells = [task, f"{steps:,}", str(len(final)), over_seeds(final, count=False),
                 f"{untrained[0].mean():.1f}" if untrained else "-"]
        for algo in ("SAC", "PPO"):
            p = published.get(task, {}).get(algo)
            if p is None:
                cells += [MISSING, MISSING]
                continue
            cells += [_cell(published_at(p, steps)), f"{_cell(published_at(p, p.budget))} ({p.budget:,} steps)"]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def sources(curves: dict[str, list], published: dict = PUBLISHED) -> list[str]:
    lines = []
    for task in curves:
        for algo, p in published.get(task, {}).items():
            lines.append(f"- {task} {algo}: budget {p.budget:,} env steps ({p.budget_source}); returns: "
                         + (p.points_source if p.points else "none here (the paper's curves, arXiv 2502.08844, "
                            "were not on the machine that wrote this)"))
    return lines


def load_peers(paths: list[str]) -> dict[str, dict[str, list[dict]]]:
    """bench_peers.py's curves.jsonl rows of Brax's SAC and PPO on dmc/<task>: {task: {"SAC": rows, ...}}."""
    peers: dict[str, dict[str, list[dict]]] = {}
    for path in paths:
        with open(path) as f:
            for row in map(json.loads, filter(str.strip, f)):
                if row["env"].startswith("dmc/") and row["agent"] != "pddpg":
                    peers.setdefault(row["env"][4:], {}).setdefault(row["agent"].upper(), []).append(row)
    return peers


def seed_finals(rows: list[dict]) -> list[dict]:
    """Each finished seed's last evaluation. A run stopped by its time limit
    ends short of its budget (bench_peers' rows carry it; without one, short of the furthest seed's)."""
    return [r for r in bench_peers.finals(rows) if unfinished(r, rows) is None]


def unfinished(last: dict, rows: list[dict]) -> str | None:
    """Why a seed's last evaluation `last` is not its final score, or None: it stopped short of its
    budget (a time limit) or never evaluated past the start, or its return is NaN (diverged)."""
    furthest = max((r["env_steps"] for r in bench_peers.finals(rows)), default=0)
    budget = last.get("budget", furthest)
    if last["env_steps"] <= 0:
        return "no evaluation after env step 0"
    if last["env_steps"] < budget:
        return f"stopped at {last['env_steps']:,} of {budget:,} env steps (a time limit)"
    if not np.isfinite(last["eval_return"]):
        return "diverged: eval return NaN"
    return None


def dropped_lines(curves: dict[str, list], peers: dict[str, dict[str, list[dict]]] | None = None,
                  rows: dict[str, list[dict]] | None = None) -> list[str]:
    """Markdown: every seed left out of a number and why: a peer's seed that did not finish (measured
    table), one of ours whose eval return is NaN at an evaluation (its mean there is over the rest)."""
    out = []
    for task, points in curves.items():
        for algo, peer_rows in (peers or {}).get(task, {}).items():
            for last in bench_peers.finals(peer_rows):
                why = unfinished(last, peer_rows)
                if why:
                    out.append(f"| {task} | {algo} | {last.get('seed')} | {why} |")
        for r in (rows or {}).get(task, []):
            if not np.isfinite(r["eval_return"]):
                out.append(f"| {task} | ours | {r['seed']} | diverged: eval return NaN at env step {r['env_steps']:,} |")
    if not out:
        return ["Dropped seeds: none."]
    return [f"Dropped seeds: {len(out)}, left out of the numbers they would enter:", "",
            "| task | agent | seed | why |", "|---|---|---|---|", *out]


def over_seeds(returns, where: str = "", count: bool = True) -> str:
    """'median [95% CI]; mean m (n seeds...)' (stats.median: an order-statistic interval, which covers on
    bimodal returns where a mean's t interval does not); one seed has no interval, so its return alone.
    NaN returns (diverged seeds) are left out, and listed by dropped_lines."""
    returns = np.asarray(returns, np.float64)
    returns = returns[np.isfinite(returns)]
    seeds = f"{len(returns)} seed" + "s" * (len(returns) != 1)
    return stats.median_and_mean(returns) + f" ({seeds}{where})" * count


def measured_table(curves: dict[str, list], peers: dict[str, dict[str, list[dict]]]) -> list[str]:
    """Ours beside the measured peers at equal env steps: each peer's finished seeds at their last evaluation
    (median [95% CI]; mean), ours at our last evaluation within SAC's env steps (PPO may run past them: its
    cell says so)."""
    lines = ["| task | env steps | ours: eval return, median [95% CI]; mean | SAC | PPO (its env steps) | "
             "wall-clock s: ours, SAC, PPO |", "|---" * 6 + "|"]
    for task, points in curves.items():
        measured = peers.get(task, {})
        ends = {algo: finished for algo, rows in measured.items() if (finished := seed_finals(rows))}
        if not ends:
            continue
        at = min(r["env_steps"] for r in ends.get("SAC", next(iter(ends.values()))))
        ours = [p for p in points if p[0] <= at]
        if not ours:
            continue
        steps, wall, returns = ours[-1]
        cells = [task, f"{steps:,}", over_seeds(returns)]
        for algo in ("SAC", "PPO"):
            rows = ends.get(algo)
            if not rows:
                cells.append("no finished run")
                continue
            algo_steps = round(np.mean([r["env_steps"] for r in rows]))
            where = f", {algo_steps:,} steps" if algo == "PPO" else ""
            cells.append(over_seeds([r["eval_return"] for r in rows], where))
        seconds = [f"{np.mean([r['seconds'] for r in ends[a]]):.0f}" if a in ends else "-" for a in ("SAC", "PPO")]
        cells.append(", ".join([f"{wall:.0f}", *seconds]))
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def curve_lines(curves: dict[str, list]) -> list[str]:
    lines = ["| task | env steps | wall-clock s | eval return, median [95% CI]; mean |", "|---|---|---|---|"]
    for task, points in curves.items():
        lines += [f"| {task} | {s:,} | {w:.0f} | {over_seeds(r, count=False)} |" for s, w, r in points]
    return lines


def found(root: str) -> list[str]:
    """The tasks under `root` that have a sweep.csv."""
    return sorted(t for t in os.listdir(root) if os.path.isfile(os.path.join(root, t, "sweep.csv")))


def provenance(root: str, task: str) -> str:
    """Where a task's run came from: the date and commit, device and command lines that sweep.py's
    report (<task>/sweep.md) opens with, or a note that it is missing."""
    return f"- {task}: " + opening(os.path.join(root, task, "sweep.md"))


def opening(report_path: str) -> str:
    """A report's first three lines (experiments/report.header: what, when, commit, device, command)
    joined, or a note that the report is missing."""
    if not os.path.isfile(report_path):
        return f"no {os.path.basename(report_path)}, so its date, commit, device and command are unknown"
    with open(report_path) as f:
        head = [line.strip() for _, line in zip(range(3), f)]
    return "; ".join(line.lstrip("# ") for line in head if line)


def report(root: str, tasks: list[str], published: dict = PUBLISHED, peers: dict | None = None,
           peer_sources: list[str] = ()) -> list[str]:
    rows = {t: load(os.path.join(root, t, "sweep.csv")) for t in tasks}
    curves = {t: curve(rows[t]) for t in tasks}
    measured = []
    if peers:
        measured = ["## Measured: Brax's SAC and PPO with Playground's configs, at equal env steps", "",
                    "Each peer: brax.training.agents.<sac|ppo>.train with the task's config from "
                    f"{CONFIGS}, on Playground's env in its training wrapper, its budget set to our env steps "
                    "(experiments/bench_peers.py); over seeds at the last evaluation, the median [95% CI] and the mean. "
                    "Wall-clock includes compilation; runs that shared a card count its other work too, and "
                    "ours and the peers may have run on different cards (Runs, Peer runs): compare it only "
                    "where the devices match.", "",
                    *measured_table(curves, peers), "", "Peer runs:",
                    *(f"- {path}: " + opening(os.path.join(os.path.dirname(path), "peers.md"))
                      for path in peer_sources), ""]
    return ["# DM Control: our defaults beside Playground's Brax SAC and PPO", "", *measured,
            f"Our runs: experiments/sweep.py env=dmc/<task> (each task's env group), {root}/<task>/sweep.csv. "
            "'at our env steps': the published return at the env steps our runs reached; 'at its budget': at "
            "the published run's own budget.", "", *table(curves, published), "",
            "Runs:", *(provenance(root, t) for t in tasks), "", "Sources:", *sources(curves, published), "",
            *dropped_lines(curves, peers, rows), "",
            "## Eval return against env steps (ours)", "", *curve_lines(curves)]


def main(argv=None) -> int:
    p = guard.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("root", help="a directory of <task>/sweep.csv (gpu_suite.sh dmc: $OUT/dmc)")
    p.add_argument("--tasks", nargs="*", default=None, help="these tasks only (default: every <task>/sweep.csv)")
    p.add_argument("--peers", nargs="*", default=[], metavar="CURVES",
                   help="bench_peers.py's curves.jsonl files of Brax's SAC/PPO on these tasks (measured peers)")
    p.add_argument("--out", default=None, help="also write the report here")
    args = p.parse_args(argv)
    for path in args.peers:
        if not os.path.isfile(path):
            print(f"error: --peers {path}: no such file", file=sys.stderr)
            return 2
    have = found(args.root) if os.path.isdir(args.root) else []
    tasks = args.tasks or have
    missing = [t for t in tasks if t not in have]
    if not tasks or missing:
        print(f"error: no {args.root}/{missing[0] if missing else '<task>'}/sweep.csv"
              f" (found: {', '.join(have) or 'none'})", file=sys.stderr)
        return 2
    lines = report(args.root, tasks, peers=load_peers(args.peers), peer_sources=args.peers)
    report_file.write(args.out, lines)
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())

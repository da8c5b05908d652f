"""`python -m pddpg_jax.plot RUN_DIR_OR_EXPERIMENT_DIR [...] [--out DIR]`: the paper's figures and
summary.md for any set of runs (pddpg_jax/plotting.py draws them)."""
from __future__ import annotations

from pddpg_jax.commands import guard  # first: a bad environment (MUJOCO_GL) is one line, not a traceback

import argparse
import os
import sys

from pddpg_jax import plotting, rundir
from pddpg_jax.cli_config import UsageError
from pddpg_jax.plotting import (find_runs, finished_and_missing, groups, paper_figures, pooling_refusal, summary,
                                unreadable_lines)


def main(argv=None) -> int:
    p = guard.ArgumentParser(prog="python -m pddpg_jax.plot", description=plotting.__doc__,
                             formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("paths", nargs="+", help="run directories, or directories holding them (an experiment)")
    p.add_argument("--out", default=None, help="where the figures and summary.md go (default: the first path)")
    args = p.parse_args(argv)
    missing_paths = [path for path in args.paths if not os.path.isdir(path)]
    if missing_paths:
        print(f"error: {missing_paths[0]!r} is not a directory", file=sys.stderr)
        return 2
    out = args.out or args.paths[0]
    problem = rundir.why_unwritable(out)  # before the seconds of reading and drawing
    if problem:
        print(f"error: --out {out!r} cannot be written: {problem}; choose --out DIR", file=sys.stderr)
        return 2
    unreadable: list = []  # runs whose metrics.jsonl does not parse (a line torn by a kill): listed, not fatal
    try:
        found = find_runs(args.paths, unreadable)
        why = pooling_refusal(found)
        runs, missing = finished_and_missing(found)
    except (rundir.RunDirError, UsageError) as e:  # a run's config.yaml damaged, or edited into nonsense
        print(f"error: {e}", file=sys.stderr)
        return 2
    if why:
        print(f"error: {why}", file=sys.stderr)
        return 2
    if not runs:
        print(f"error: no finished run (config.yaml, and metrics.jsonl up to train.total_steps) under "
              f"{', '.join(args.paths)}" + (f"; {len(missing)} unfinished" if missing else ""), file=sys.stderr)
        return 2
    os.makedirs(out, exist_ok=True)
    by_group = groups(runs)
    written = paper_figures(by_group, out)
    lines = summary(by_group, missing) + unreadable_lines(unreadable)
    with open(os.path.join(out, "summary.md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    print("\n".join(lines))
    print(f"\n{len(runs)} finished runs in {len(by_group)} groups, {len(missing)} unfinished; wrote "
          f"{', '.join(written + [os.path.join(out, 'summary.md')])}")
    return 0

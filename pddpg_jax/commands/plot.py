"""`python -m pddpg_jax.plot RUN_DIR_OR_EXPERIMENT_DIR [...] [--out DIR]`: the paper's figures and
summary.md for any set of runs (pddpg_jax/plot.py draws them)."""
from __future__ import annotations

from pddpg_jax.commands import guard  # first: a bad environment (MUJOCO_GL) is one line, not a traceback

import argparse
import os
import sys

from pddpg_jax import plot
from pddpg_jax.plot import figures, find_runs, groups, summary


def main(argv=None) -> int:
    p = guard.ArgumentParser(prog="python -m pddpg_jax.plot", description=plot.__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("paths", nargs="+", help="run directories, or directories holding them (an experiment)")
    p.add_argument("--out", default=None, help="where the figures and summary.md go (default: the first path)")
    args = p.parse_args(argv)
    missing = [path for path in args.paths if not os.path.isdir(path)]
    if missing:
        print(f"error: {missing[0]!r} is not a directory", file=sys.stderr)
        return 2
    runs = find_runs(args.paths)
    if not runs:
        print(f"error: no run directory (config.yaml and metrics.jsonl) under {', '.join(args.paths)}", file=sys.stderr)
        return 2
    out = args.out or args.paths[0]
    os.makedirs(out, exist_ok=True)
    try:
        by_group = groups(runs)
        written = figures(by_group, out)
        lines = summary(by_group)
    except ImportError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    with open(os.path.join(out, "summary.md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    print("\n".join(lines))
    print(f"\n{len(runs)} runs in {len(by_group)} groups; wrote {', '.join(written + [os.path.join(out, 'summary.md')])}")
    return 0

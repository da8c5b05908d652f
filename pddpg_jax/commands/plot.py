"""`python -m pddpg_jax.plot RUN_DIR_OR_EXPERIMENT_DIR [...] [--out DIR]`: the paper's figures and
summary.md for any set of runs (pddpg_jax/plotting.py draws them)."""
from __future__ import annotations

from pddpg_jax import guard  # first: a bad environment (MUJOCO_GL) is one line, not a traceback

import argparse
import sys

from pddpg_jax import plotting


def main(argv=None) -> int:
    p = guard.ArgumentParser(prog="python -m pddpg_jax.plot", description=plotting.__doc__,
                             formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("paths", nargs="+", help="run directories, or directories holding them (an experiment)")
    p.add_argument("--out", default=None, help="where the figures and summary.md go (default: the first path)")
    p.add_argument("--stopped", action="store_true", help="read a task none of whose runs finished (a grid stopped "
                   "by a deadline) at the last env step all its runs reached, saying so in summary.md")
    args = p.parse_args(argv)
    try:
        print(plotting.figures_and_summary(args.paths, args.out, args.stopped))
    except plotting.PlotError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0

"""Unpacks the archives a GPU call's `gpu_suite.sh paper TASK...` part returns into the results tree.

    python experiments/paper_unpack.py /work/.device/.../paper_hopper.tar.xz ... [--into experiments/results/paper]

Each archive holds (part of) one task's directory: its runs (config.yaml, metrics.csv), figures,
summary, card.txt, commit.txt, command.txt, log.txt. It is merged into <into>/<task>/ (a task packed
in two, or whose seeds ran in two calls, `paper.py --first-seed`, comes together; a run that came
before is replaced by the new one; --replace starts the task's directory anew). Every run's
metrics.jsonl is left out of the archive and not rebuilt: its metrics.csv holds the same rows, which the
plots and reports read where no JSONL is (metrics_log.read_rows), so a committed task keeps one copy
(80 runs of 1,000 rows: 16 MB of CSV, 42 MB more as JSONL). The figures and summary.md are drawn again
from all the task's runs; then it lists what each task holds.
"""
from __future__ import annotations

from pddpg_jax import guard  # first: a bad environment (MUJOCO_GL) is one line, not a traceback

import argparse
import os
import shutil
import sys
import tarfile
import tempfile

from pddpg_jax import plotting


def unpack(archive: str, into: str, seen: set, replace: bool = False) -> str:
    """Extracts `archive` (one top-level task directory) into `into`, merging (or with `replace`,
    replacing the task's directory unless an earlier archive of this call, in `seen`, brought it)."""
    with tarfile.open(archive) as tar, tempfile.TemporaryDirectory(dir=into) as tmp:
        tops = {m.name.lstrip("./").split("/")[0] for m in tar.getmembers() if m.name.strip("./")}
        if len(tops) != 1:
            raise ValueError(f"{archive}: expected one task directory, found {sorted(tops) or 'none'}")
        tar.extractall(tmp, filter="data")
        (task,) = tops
        target = os.path.join(into, task)
        if replace and target not in seen:
            shutil.rmtree(target, ignore_errors=True)
        seen.add(target)
        shutil.copytree(os.path.join(tmp, task), target, dirs_exist_ok=True)
    return target


def describe(task_dir: str) -> str:
    runs = [here for here, _, files in os.walk(task_dir) if "metrics.csv" in files]
    done = os.path.exists(os.path.join(task_dir, "done"))
    card = os.path.join(task_dir, "card.txt")
    card = open(card).read().strip() if os.path.exists(card) else "?"
    return f"{task_dir}: {len(runs)} runs, {'finished' if done else 'NOT finished'}, card: {card}"


def main(argv=None) -> int:
    p = guard.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("archives", nargs="+")
    p.add_argument("--replace", action="store_true", help="drop what a task's directory held before")
    p.add_argument("--into", default=os.path.join(os.path.dirname(os.path.abspath(__file__)), "results", "paper"))
    p.add_argument("--stopped", action="store_true", help="a task whose grid stopped before its end (no run "
                   "finished): drawn at the last env step all its runs reached, as `python -m pddpg_jax.plot --stopped`")
    args = p.parse_args(argv)
    for archive in args.archives:  # every one before the first is unpacked: a bad input is exit 2, nothing written
        if not os.path.isfile(archive):
            p.error(f"archive {archive!r} does not exist")
        if not tarfile.is_tarfile(archive):
            p.error(f"{archive!r} is not a tar archive (gpu_suite.sh paper returns paper_<task>.tar.xz)")
    os.makedirs(args.into, exist_ok=True)
    tasks: set = set()
    try:
        for archive in args.archives:
            unpack(archive, args.into, tasks, args.replace)
    except (OSError, ValueError, tarfile.TarError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    for target in sorted(tasks):
        for here, _, files in os.walk(target):
            if "metrics.csv" in files and "metrics.jsonl" in files:  # a JSONL of a run the archive replaced
                os.remove(os.path.join(here, "metrics.jsonl"))
        try:
            print(plotting.figures_and_summary([target], stopped=args.stopped))
        except plotting.PlotError as e:
            print(f"error: {e}", file=sys.stderr)
        print(describe(target))
    return 0


if __name__ == "__main__":
    sys.exit(main())

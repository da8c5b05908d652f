"""Unpacks the archives a GPU call's `gpu_suite.sh paper TASK...` part returns into the results tree.

    python experiments/paper_unpack.py /work/.device/.../paper_hopper.tgz ... [--into experiments/results/paper]

Each archive holds one task's directory (its runs, figures, summary, card.txt, commit.txt,
command.txt, log.txt); it replaces <into>/<task>/. Then it lists what each task holds.
"""
from __future__ import annotations

import argparse
import os
import shutil
import sys
import tarfile
import tempfile


def unpack(archive: str, into: str) -> str:
    """Extracts `archive` (one top-level task directory) into `into`; returns the task's path."""
    with tarfile.open(archive) as tar, tempfile.TemporaryDirectory(dir=into) as tmp:
        tops = {m.name.lstrip("./").split("/")[0] for m in tar.getmembers() if m.name.strip("./")}
        if len(tops) != 1:
            raise ValueError(f"{archive}: expected one task directory, found {sorted(tops) or 'none'}")
        tar.extractall(tmp, filter="data")
        (task,) = tops
        target = os.path.join(into, task)
        shutil.rmtree(target, ignore_errors=True)
        shutil.move(os.path.join(tmp, task), target)
    return target


def describe(task_dir: str) -> str:
    runs = sum("metrics.csv" in files for _, _, files in os.walk(task_dir))
    done = os.path.exists(os.path.join(task_dir, "done"))
    card = open(os.path.join(task_dir, "card.txt")).read().strip() if os.path.exists(os.path.join(task_dir, "card.txt")) else "?"
    return f"{task_dir}: {runs} runs, {'finished' if done else 'NOT finished'}, card: {card}"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("archives", nargs="+")
    p.add_argument("--into", default=os.path.join(os.path.dirname(__file__), "results", "paper"))
    args = p.parse_args(argv)
    os.makedirs(args.into, exist_ok=True)
    for archive in args.archives:
        try:
            print(describe(unpack(archive, args.into)))
        except (OSError, ValueError, tarfile.TarError) as e:
            print(f"error: {e}", file=sys.stderr)
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())

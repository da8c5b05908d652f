"""How much of the test suite's time is JAX compiling, from a run with PDDPG_TEST_COMPILE_LOG set:

    PDDPG_TEST_COMPILE_LOG=/tmp/compile.jsonl python -m pytest -q -n 2 --dist loadfile --durations=0 > /tmp/suite.log
    python experiments/suite_compile.py /tmp/compile.jsonl [--durations /tmp/suite.log]

Per test file: the seconds of tracing (jaxpr), lowering (MLIR) and XLA's backend compile in the pytest
workers (the CLI subprocesses' own compiles are not in it), beside the file's time from pytest's
--durations, when given; of the backend's time, what loading from the persistent cache took, and what JAX reckons
the cache saved (programs that compile in under a second are not cached: tests/conftest.py)."""
from __future__ import annotations

from pddpg_jax import guard  # first: a bad environment (MUJOCO_GL) is one line, not a traceback

import argparse
import collections
import json
import re
import sys

PARTS = ("jaxpr_trace_duration", "jaxpr_to_mlir_module_duration", "backend_compile_duration", "cache_retrieval_time_sec",
         "compile_time_saved_sec")


def main(argv=None) -> int:
    p = guard.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("log", help="the PDDPG_TEST_COMPILE_LOG file")
    p.add_argument("--durations", help="pytest's output with --durations=0, for each file's time")
    args = p.parse_args(argv)
    try:
        rows = [json.loads(line) for line in open(args.log)]
        durations = open(args.durations).read() if args.durations else ""
    except OSError as e:
        print(f"error: cannot read {e.filename}: {e.strerror}", file=sys.stderr)
        return 2
    except ValueError as e:
        print(f"error: {args.log} is not a PDDPG_TEST_COMPILE_LOG file (one JSON object a line): {e}", file=sys.stderr)
        return 2
    spent = collections.defaultdict(collections.Counter)
    for row in rows:
        spent[row["test"].split("::")[0]].update({k: row.get(k, 0.0) for k in PARTS})
    took = collections.Counter()
    for seconds, path in re.findall(r"^([0-9.]+)s (?:call|setup|teardown) +([^:\s]+)::", durations, re.M):
        took[path] += float(seconds)
    print("| file | pytest's time, s | trace, s | lower, s | XLA compile (cache loads included), s | cache loads, s | "
          "saved by the cache, s |")
    print("|---" * 7 + "|")
    order = sorted(set(spent) | set(took), key=lambda f: -(took[f] or sum(spent[f].values())))
    for f in order:
        s = spent[f]
        print(f"| {f} | {took[f]:.0f} | " + " | ".join(f"{s[k]:.0f}" for k in PARTS) + " |")
    total = sum(spent.values(), collections.Counter())
    print(f"| all | {sum(took.values()):.0f} | " + " | ".join(f"{total[k]:.0f}" for k in PARTS) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())

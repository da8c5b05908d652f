"""The commit a benchmark report names. The GPU machine's copy of the git metadata can be stale (it
has named an older commit than the tree that ran), so a device command states the real one:
`PDDPG_COMMIT=<hash> bash experiments/gpu_suite.sh ...`, with the hash taken from this checkout."""
from __future__ import annotations

import os
import subprocess


def commit() -> str:
    if os.environ.get("PDDPG_COMMIT"):
        return os.environ["PDDPG_COMMIT"]
    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return out.stdout.strip() or "unknown"

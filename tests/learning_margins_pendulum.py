"""Measures the margins of tests/test_learning_pendulum.py: its seeds' scores with the library as it is
and with a bug of tests/learning_margins.py planted (or `random`: random actions until the last
iteration). Not collected by pytest (minutes per run on the 2-core CPU).

    PYTHONPATH=. python tests/learning_margins_pendulum.py none 1       # seed key 1, as it is
    PYTHONPATH=. python tests/learning_margins_pendulum.py td_sign 0
"""
from __future__ import annotations

import json
import os
import sys
import time

os.environ.setdefault("JAX_PLATFORMS", "cpu")
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from learning_margins import plant  # noqa: E402
from test_learning_pendulum import STEPS, final_scores, pendulum_config  # noqa: E402


def main(bug: str, seed: int) -> None:
    overrides = [f"train.learning_starts={STEPS - 1}"] if bug == "random" else []
    if bug not in ("none", "random"):
        plant(bug)
    t0 = time.time()
    scores = final_scores(pendulum_config(*overrides), seed=seed)
    print(json.dumps({"bug": bug, "seed": seed, "scores": scores.round(1).tolist(),
                      "seconds": round(time.time() - t0)}))


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]))

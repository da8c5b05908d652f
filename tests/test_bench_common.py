"""What the benchmarks share (experiments/bench_common.py): each step timed in turn, the state handed on."""
import os
import sys

import jax.numpy as jnp

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "experiments"))
import bench_common  # noqa: E402


def test_time_steps_times_each_step_and_hands_the_state_on():
    def add(state, i, inputs):
        return state + inputs, jnp.float32(0)

    def read(state, i, inputs):
        return state, state.sum()

    row, state = bench_common.time_steps({"add": add, "sample": read}, jnp.zeros(3), jnp.ones(3), iters=4, reps=2)
    assert list(row) == ["add", "sample"] and all(us > 0 for us in row.values())
    # add ran 1 (warm-up) + 2 (reps) calls of 4 iterations; the unchanged "sample" step left the state alone
    assert state.tolist() == [12.0, 12.0, 12.0]

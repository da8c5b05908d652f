"""What the benchmarks share: timing a step in a device loop (bench_replay), and programs compiled
ahead of time, concurrently, then timed call by call (bench_train, bench_update, profile_update)."""
from __future__ import annotations

import concurrent.futures
import dataclasses
import statistics
import time
from typing import Callable

import jax
import jax.numpy as jnp


def time_loop(step: Callable, state, inputs, iters: int, reps: int, barrier: bool):
    """Microseconds per ``step(state, i, inputs) -> (state, scalar)`` run `iters` times in one jitted
    fori_loop, the best of `reps` calls after a warm-up; returns (us, state)."""

    def loop(state, inputs):
        def body(i, carry):
            state, acc = carry
            if barrier:  # the step leaves the state unchanged: stop XLA hoisting it
                state = jax.lax.optimization_barrier(state)
            state, out = step(state, i, inputs)
            return state, acc + out

        return jax.lax.fori_loop(0, iters, body, (state, jnp.zeros((), jnp.float32)))

    run = jax.jit(loop, donate_argnums=0)
    state, acc = run(state, inputs)  # compile + warm up
    jax.block_until_ready(acc)
    best = float("inf")
    for _ in range(reps):
        start = time.perf_counter()
        state, acc = run(state, inputs)
        jax.block_until_ready(acc)
        best = min(best, time.perf_counter() - start)
    return best / iters * 1e6, state


def time_steps(steps: dict[str, Callable], state, inputs, iters: int, reps: int, unchanged=("sample",)):
    """{name: microseconds per step} of each of `steps` in turn (time_loop), the state handed on from one
    to the next; the steps named in `unchanged` leave the state as it is. Returns (row, state)."""
    row = {}
    for name, step in steps.items():
        row[name], state = time_loop(step, state, inputs, iters, reps, name in unchanged)
    return row, state


@dataclasses.dataclass
class Job:
    """One program to time, fn(state) -> state, and the program that makes its first state,
    init(*init_args) -> state; both are compiled ahead of time (compile_all)."""
    label: tuple
    fn: Callable            # jitted, donating its state
    init: Callable          # jitted
    init_args: tuple
    lowered: object = None
    lowered_init: object = None
    compiled: object = None
    compiled_init: object = None
    compile_s: float = 0.0


def compile_all(jobs: list[Job], workers: int):
    """Lower each job's programs (tracing needs the GIL), then compile them all concurrently."""
    t0 = time.perf_counter()
    for job in jobs:
        job.lowered_init = job.init.lower(*job.init_args)
        job.lowered = job.fn.lower(jax.eval_shape(job.init, *job.init_args))
    t1 = time.perf_counter()

    def compile_one(job):
        t = time.perf_counter()
        job.compiled = job.lowered.compile()
        job.compile_s = time.perf_counter() - t
        job.compiled_init = job.lowered_init.compile()

    with concurrent.futures.ThreadPoolExecutor(max_workers=workers) as pool:
        list(pool.map(compile_one, jobs))
    print(f"lowered {len(jobs)} programs in {t1 - t0:.1f} s, compiled them in {time.perf_counter() - t1:.1f} s "
          f"with {workers} threads", flush=True)


def seconds_per_call(job: Job, repeats: int) -> float:
    """The median of `repeats` calls of a compiled job, after one warm-up call."""
    state = jax.block_until_ready(job.compiled(job.compiled_init(*job.init_args)))  # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        state = jax.block_until_ready(job.compiled(state))
        times.append(time.perf_counter() - t0)
    del state
    return statistics.median(times)

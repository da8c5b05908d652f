"""Benchmark replay buffers: add, sample, update and sample+update per call.

Compares the prioritized buffer's two samplers ("cumsum": prefix sums and binary
searches; "blocks": per-block sums kept) with uniform replay and with Flashbax's prioritised flat
buffer, on Ant-sized transitions (obs 27, action 8, reward, next_obs 27,
terminated; float32), for several capacities and batch sizes.

Each operation runs ITERS times inside one jitted ``lax.fori_loop`` with the
state donated, so dispatch is excluded; the first call compiles and warms up,
the best of REPS later calls is reported, in microseconds per operation. In the
sample-only loop the state passes through ``lax.optimization_barrier`` each
iteration so XLA cannot hoist work on the unchanged state out of the loop (e.g.
the cumsum of the leaves), which a real training loop would not allow either;
the other loops change the state anyway and go without it.

Buffers start full (random transitions; our prioritized ones also get random
priorities). ``add`` writes ``batch`` transitions per call; ``update`` writes
``batch`` random priorities (random indices, so duplicates occur);
``sample+update`` samples then updates the sampled indices, as a learner does.

Flashbax (imported lazily; install it yourself, it is not a project
dependency) stores time steps and samples (first, second) pairs, so it is given
the natural time-step item (obs, action, reward, terminated) and builds
next_obs from the pair; it returns probabilities, not IS weights.

A last section measures sampling accuracy (experiments/replay_accuracy.py): for the
prioritized buffers at ``--accuracy-capacities`` (default 2^20 and 2^22), 40 draws per
slot in batches of 256 from a full buffer of exponentially distributed |TD|, the per-slot
counts' chi-square z and never-drawn slots against the exact float64 procedure's
expectations. On CPU it takes ~15 s per buffer at 2^20 and ~1 min at 2^22.

Nothing is caught: an implementation that fails stops the run with a traceback and a
non-zero exit. Flashbax is run by default only if it is installed; named in ``--impls``,
it must be.

    python experiments/bench_replay.py                # full run (GPU: a few minutes)
    python experiments/bench_replay.py --quick        # tiny CPU smoke test
    python experiments/bench_replay.py --out experiments/results/replay_h100.md
    python experiments/bench_replay.py --accuracy-only --impls cumsum blocks   # accuracy only
"""

from __future__ import annotations

from pddpg_jax import guard  # first: a bad environment (MUJOCO_GL) is one line, not a traceback

import sys
import time
from typing import Callable

import jax
import jax.numpy as jnp

import report
from bench_common import time_steps
import replay_accuracy

from pddpg_jax import replay  # needs JAX and Flax only: the package imports Brax with the trainer, lazily

OBS, ACT = 27, 8
ALPHA, BETA, EPS = 0.6, 0.4, 1e-6
OPS = ("add", "sample", "update", "sample+update")


def ant_transitions(key: jax.Array, count: int) -> dict:
    k_obs, k_act, k_rew, k_next = jax.random.split(key, 4)
    return {
        "obs": jax.random.normal(k_obs, (count, OBS)),
        "action": jax.random.uniform(k_act, (count, ACT), minval=-1, maxval=1),
        "reward": jax.random.normal(k_rew, (count,)),
        "next_obs": jax.random.normal(k_next, (count, OBS)),
        "terminated": jnp.zeros((count,), jnp.float32),
    }


def checksum(tree) -> jax.Array:
    # Consumes every sampled array so XLA cannot drop the gathers.
    return sum(jnp.sum(x).astype(jnp.float32) for x in jax.tree.leaves(tree))


def step_inputs(key, batch: int, capacity: int, iters: int, new_items: Callable) -> dict:
    """What the timed steps read: `batch` new items (new_items(key, count)), and per iteration `batch`
    slots and |TD| errors; the same for every buffer."""
    k_idx, k_td, k_add = jax.random.split(jax.random.fold_in(key, batch), 3)
    return {"new": new_items(k_add, batch), "indices": jax.random.randint(k_idx, (iters, batch), 0, capacity),
            "td": jax.random.normal(k_td, (iters, batch))}


# ----------------------------------------------------------------------------
# Our buffers (cumsum, blocks, uniform) share one interface.


def bench_ours(buf: replay.ReplayBuffer, capacity: int, batches, iters: int, reps: int):
    key = jax.random.key(0)

    @jax.jit
    def filled():
        state = buf.init(jax.tree.map(lambda x: x[0], ant_transitions(key, 1)))
        state = buf.add(state, ant_transitions(key, capacity))
        td = jax.random.normal(jax.random.fold_in(key, 1), (capacity,))
        return buf.update(state, jnp.arange(capacity), td)

    state = filled()
    results = {}
    for batch in batches:
        inputs = step_inputs(key, batch, capacity, iters, ant_transitions)

        def add(state, i, inp):
            return buf.add(state, inp["new"]), jnp.float32(0)

        def sample(state, i, inp):
            data, idx, w = buf.sample(state, jax.random.fold_in(key, i), batch, BETA)
            return state, checksum((data, idx, w))

        def update(state, i, inp):
            return buf.update(state, inp["indices"][i], inp["td"][i]), jnp.float32(0)

        def sample_update(state, i, inp):
            data, idx, w = buf.sample(state, jax.random.fold_in(key, i), batch, BETA)
            return buf.update(state, idx, inp["td"][i]), checksum((data, w))

        results[batch], state = time_steps(dict(zip(OPS, (add, sample, update, sample_update))), state, inputs,
                                           iters, reps)
    return results


# ----------------------------------------------------------------------------
# Flashbax, for reference.


def bench_flashbax(capacity: int, batches, iters: int, reps: int):
    import flashbax  # lazily: optional, not a project dependency

    backend = jax.default_backend()
    device = backend if backend in ("cpu", "gpu", "tpu") else "cpu"
    key = jax.random.key(0)
    results = {}
    for batch in batches:
        buf = flashbax.make_prioritised_flat_buffer(
            max_length=capacity,
            min_length=batch,
            sample_batch_size=batch,
            add_batch_size=batch,
            priority_exponent=ALPHA,
            device=device,
        )

        def timestep(k, count):
            item = ant_transitions(k, count)
            del item["next_obs"]  # a flat buffer pairs consecutive steps
            return item

        @jax.jit
        def filled():
            state = buf.init(jax.tree.map(lambda x: x[0], timestep(key, 1)))
            new = timestep(key, batch)
            return jax.lax.fori_loop(
                0, capacity // batch, lambda _, s: buf.add(s, new), state
            )

        state = filled()
        inputs = step_inputs(key, batch, capacity, iters, timestep)

        def add(state, i, inp):
            return buf.add(state, inp["new"]), jnp.float32(0)

        def sample(state, i, inp):
            out = buf.sample(state, jax.random.fold_in(key, i))
            return state, checksum((out.experience, out.indices, out.probabilities))

        def update(state, i, inp):
            priorities = jnp.abs(inp["td"][i]) + EPS
            return buf.set_priorities(state, inp["indices"][i], priorities), jnp.float32(0)

        def sample_update(state, i, inp):
            out = buf.sample(state, jax.random.fold_in(key, i))
            priorities = jnp.abs(inp["td"][i]) + EPS
            state = buf.set_priorities(state, out.indices, priorities)
            return state, checksum((out.experience, out.probabilities))

        results[batch], state = time_steps(dict(zip(OPS, (add, sample, update, sample_update))), state, inputs,
                                           iters, reps)
        del state
    return results


# ----------------------------------------------------------------------------
# Report.


def header(args) -> str:
    return "\n".join(report.header(
        "Replay buffer benchmark",
        f"- {args.iters} iterations per jitted fori_loop, best of {args.reps}; alpha={ALPHA}, beta={BETA}; "
        "Ant transition = 64 float32",
        "- times in microseconds per call; `fbx/this` and `this/uniform` compare sample+update"))


def fmt(value: float) -> str:
    return f"{value:.1f}" if value < 1000 else f"{value:.0f}"


def table(results: dict, capacities, batches, impls) -> str:
    cols = ["capacity", "batch", "impl", *[f"{op} us" for op in OPS], "fbx/this", "this/uniform"]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for capacity in capacities:
        for batch in batches:
            row_of = {impl: results.get((capacity, batch, impl), {}) for impl in impls}
            uniform = row_of.get("uniform", {}).get("sample+update")
            fbx = row_of.get("flashbax", {}).get("sample+update")
            for impl in impls:
                row = row_of[impl]
                cells = [f"2^{capacity.bit_length() - 1}", str(batch), impl]
                if not row:  # batch > capacity
                    cells += ["not run"] + [""] * (len(cols) - 4)
                else:
                    cells += [fmt(row[op]) for op in OPS]
                    ours = impl in ("cumsum", "blocks")
                    su = row["sample+update"]
                    cells.append(f"{fbx / su:.2f}" if ours and fbx else "")
                    cells.append(f"{su / uniform:.2f}" if ours and uniform else "")
                lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def accuracy_table(rows: dict) -> str:
    cols = ["capacity", "impl", "draws", "z", "exact z", "two-level z", "never drawn",
            "exact never drawn", "two-level never drawn", "zero-leaf draws", "s"]
    lines = [
        "## Sampling accuracy",
        "",
        "Exponentially distributed |TD| in a full buffer; per-slot counts of the draws against the "
        "exact stratified procedure in float64 on the same leaves (experiments/replay_accuracy.py): "
        "chi-square z of the counts against `leaf / total` and its expected value for the exact "
        "procedure (sd about 1), never-drawn slots and their expected number (+- sd). The sampler "
        "stratifies over blocks of ~sqrt(capacity) slots, not over slots: the `two-level` columns "
        "are the expectations of that procedure done exactly; the two agree while the batch is "
        "small against the number of blocks.",
        "",
        "| " + " | ".join(cols) + " |",
        "|" + "---|" * len(cols),
    ]
    for (capacity, impl), r in rows.items():
        cells = [
            f"2^{capacity.bit_length() - 1}", impl, f"{r['draws']:,}", f"{r['z']:+.2f}",
            f"{r['exact_z']:+.2f}", f"{r['two_level_z']:+.2f}", f"{r['never_drawn']:,}",
            f"{r['exact_never_drawn']:,.0f} +- {r['exact_never_drawn_sd']:.0f}",
            f"{r['two_level_never_drawn']:,.0f}",
            str(r["zero_leaf_draws"]), f"{r['seconds']:.1f}",
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def run_accuracy(args, impls, start: float) -> dict:
    rows = {}
    for capacity in args.accuracy_capacities:
        batch = min(args.accuracy_batch, capacity)
        calls = max(1, round(args.accuracy_draws_per_slot * capacity / batch))
        for impl in impls:
            t0 = time.perf_counter()
            buf = replay.prioritized(capacity, alpha=ALPHA, eps=EPS, method=impl)
            block = replay.sum_tree.block_size(capacity)
            row = replay_accuracy.measure(buf, capacity, batch, calls, block=block)
            row["seconds"] = time.perf_counter() - t0
            rows[(capacity, impl)] = row
            print(
                f"[{time.perf_counter() - start:6.1f}s] accuracy 2^{capacity.bit_length() - 1} "
                f"{impl}: {row}",
                file=sys.stderr,
                flush=True,
            )
    return rows


def flashbax_installed() -> bool:
    try:
        import flashbax  # noqa: F401
    except ImportError:
        return False
    return True


def main() -> None:
    parser = guard.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="tiny sizes, for a CPU smoke test")
    parser.add_argument("--out", help="also write the markdown report to this path")
    parser.add_argument("--capacities", type=int, nargs="+", default=[2**17, 2**20, 2**22])
    parser.add_argument("--batches", type=int, nargs="+", default=[256, 4096])
    parser.add_argument(
        "--impls", nargs="+", choices=["cumsum", "blocks", "uniform", "flashbax"],
        help="default: cumsum blocks uniform, and flashbax if it is installed (named here, it must be)",
    )
    parser.add_argument("--iters", type=int, default=100)
    parser.add_argument("--reps", type=int, default=2)
    parser.add_argument(
        "--accuracy-capacities", type=int, nargs="*", default=[2**20, 2**22],
        help="capacities of the sampling-accuracy section (none: skip it)",
    )
    parser.add_argument("--accuracy-batch", type=int, default=256)
    parser.add_argument("--accuracy-draws-per-slot", type=float, default=40.0)
    parser.add_argument("--accuracy-only", action="store_true", help="skip the timings")
    args = parser.parse_args()
    if args.quick:
        args.capacities, args.batches, args.iters, args.reps = [2**10], [64], 10, 1
        args.accuracy_capacities = [2**12]
    if args.impls is None:
        args.impls = ["cumsum", "blocks", "uniform"] + (["flashbax"] if flashbax_installed() else [])
        if "flashbax" not in args.impls:
            print("flashbax is not installed: not run", file=sys.stderr, flush=True)

    results = {}
    start = time.perf_counter()
    for capacity in [] if args.accuracy_only else args.capacities:
        batches = [b for b in args.batches if b <= capacity]
        for impl in args.impls:
            t0 = time.perf_counter()
            if impl == "flashbax":
                per_batch = bench_flashbax(capacity, batches, args.iters, args.reps)
            elif impl == "uniform":
                per_batch = bench_ours(replay.uniform(capacity), capacity, batches, args.iters, args.reps)
            else:
                buf = replay.prioritized(capacity, alpha=ALPHA, eps=EPS, method=impl)
                per_batch = bench_ours(buf, capacity, batches, args.iters, args.reps)
            for batch, row in per_batch.items():
                results[(capacity, batch, impl)] = row
            # Each measurement goes out as soon as it exists, so a run cut off by a time limit
            # still leaves its numbers in the log.
            print(
                f"[{time.perf_counter() - start:6.1f}s] capacity 2^{capacity.bit_length() - 1} "
                f"{impl}: {time.perf_counter() - t0:.1f}s {per_batch}",
                file=sys.stderr,
                flush=True,
            )
    accuracy_impls = [impl for impl in args.impls if impl in ("cumsum", "blocks")]
    accuracy = run_accuracy(args, accuracy_impls, start)

    text = header(args) + "\n"
    if not args.accuracy_only:
        text += table(results, args.capacities, args.batches, args.impls)
    if accuracy:
        text += "\n" + accuracy_table(accuracy)
    print(text)
    if args.out:
        with open(args.out, "w") as f:
            f.write(text)


if __name__ == "__main__":
    main()

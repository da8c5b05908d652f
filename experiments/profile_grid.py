"""Where the paper grid's time goes, part by part: the grid built as experiments/paper.py builds it
(preset=paper, every variant x --seeds seeds in one program), at each of --num-envs envs per run
(U = N / 2 updates per env step, one chunk = one epoch), every program compiled before any is timed.

Timed per row, each the median of --repeats calls: one chunk; the env step alone (a chunk's
iterations of it, fixed actions); acting and storing without updates (a chunk's act_and_store);
the updates alone (a chunk's U x iterations learn calls, on a filled buffer); one evaluation; the
host's work per chunk (what paper.py does between chunks: fetch the metrics, write every run's row).
Then a jax.profiler trace of one chunk: kernel time by the named scope it was traced in (train.py,
agent.py) and the largest kernels; and the compiled chunk's copies and selects of at least --min-mb
MB (whole-array copies: there should be none).

    python experiments/profile_grid.py env=hopper --num-envs 8 16 40 80 --out experiments/results/profile_grid.md
    python experiments/profile_grid.py --quick      # a CPU smoke run: Pendulum, 2 variants x 1 seed, 2 rows
"""
from __future__ import annotations

from pddpg_jax import guard  # first: a bad environment (MUJOCO_GL) is one line, not a traceback

import argparse
import functools
import glob
import os
import re
import statistics
import tempfile
import time

import jax
import jax.numpy as jnp
import numpy as np

import paper
import profile_update
import report
from pddpg_jax import agent as agent_lib
from pddpg_jax import train, variants
from pddpg_jax.cli_config import UsageError
from pddpg_jax.metrics_log import MetricsLog

# The named scopes of one iteration (pddpg_jax/train.py, pddpg_jax/agent.py), in the order it runs them.
SCOPES = ("explore", "env_step", "replay_add", "episode_end", *profile_update.SCOPES)
_DTYPE_BYTES = {"pred": 1, "s8": 1, "u8": 1, "s16": 2, "u16": 2, "f16": 2, "bf16": 2, "s32": 4, "u32": 4, "f32": 4,
                "s64": 8, "u64": 8, "f64": 8}
_INSTRUCTION = re.compile(r"^\s*(?:ROOT\s+)?%?([\w.\-]+)\s*=\s*(\w+)\[([\d,]*)\]\S*\s+(copy|select)\(")


def large_copies(hlo_text: str, min_bytes: float) -> list[tuple[str, str, int, str]]:
    """(op, shape, bytes, op_name) of every copy or select in an optimised HLO module whose result holds at
    least `min_bytes` (fused computations included): in a chunk, each is a whole array written again."""
    found = []
    for line in hlo_text.splitlines():
        m = _INSTRUCTION.match(line)
        if not m:
            continue
        name, dtype, dims, op = m.groups()
        size = int(np.prod([int(d) for d in dims.split(",") if d])) * _DTYPE_BYTES.get(dtype, 4)
        if size >= min_bytes:
            where = re.search(r'op_name="([^"]*)"', line)
            found.append((op, f"{dtype}[{dims}]", size, where.group(1) if where else name))
    return found


def row_config(overrides: list[str], num_envs: int, names: list[str], seeds: int) -> dict:
    """paper.variant_configs at `num_envs` envs per run, U = num_envs / 2, one chunk one epoch."""
    epoch = 2000
    if num_envs % 2 or epoch % num_envs:
        raise UsageError(f"--num-envs {num_envs} must be even and divide an epoch ({epoch} env steps)")
    sized = [*overrides, f"train.num_envs={num_envs}", f"train.updates_per_iteration={num_envs // 2}",
             f"train.iterations_per_chunk={epoch // num_envs}"]
    return paper.variant_configs(sized, names, seeds)


def programs(configs: dict, seeds: int):
    """(parts, {name: jitted program}) of one row: each program maps a grid state to a grid state (or metrics)."""
    cfg = paper.one_program(configs)
    parts = train.make_parts(cfg, variants=variants.runs_of(list(configs), seeds))
    bind = lambda fn: agent_lib.at_matmul_precision(functools.partial(fn, parts), cfg.agent.matmul_precision)
    iterations = cfg.train.iterations_per_chunk

    def env_steps(state):
        action = jnp.zeros((parts.runs.size, cfg.train.num_envs, parts.action_size))
        step = lambda s, _: (parts.runs.each(lambda e, a: parts.env.step(e, parts.policy.to_env(a)))(s, action), None)
        return state.replace(env_state=jax.lax.scan(step, state.env_state, None, length=iterations)[0])

    def act_and_store(parts, state):
        def step(state, _):
            keys = train._each_split(parts.runs, state.key, 4)
            return train.act_and_store(parts, state.replace(key=keys[0]), *keys[1:])[0], None
        return jax.lax.scan(step, state, None, length=iterations)[0]

    def updates(parts, state):
        def step(state, _):
            key, k_learn = train._each_split(parts.runs, state.key, 2)
            return train.learn(parts, state.replace(key=key), k_learn)[0], None
        return jax.lax.scan(step, state, None, length=iterations)[0]

    jitted = {"env step alone": jax.jit(env_steps, donate_argnums=0),
              "acting and storing, no updates": jax.jit(bind(act_and_store), donate_argnums=0),
              "updates alone": jax.jit(bind(updates), donate_argnums=0)}
    return parts, bind, jitted


def median_seconds(fn, state, repeats: int):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        state = jax.block_until_ready(fn(state))
        times.append(time.perf_counter() - t0)
    return statistics.median(times), state


def host_seconds(metrics: dict, runs: int, repeats: int) -> float:
    """paper.py's work between chunks: fetch the metrics, write each run's row (CSV, JSONL)."""
    times = []
    with tempfile.TemporaryDirectory() as out:
        for i in range(runs):
            os.makedirs(f"{out}/{i}")
        logs = [MetricsLog(f"{out}/{i}", tensorboard=False, resume_from_step=0) for i in range(runs)]
        for _ in range(repeats):
            t0 = time.perf_counter()
            got = jax.device_get(metrics)
            for i, log in enumerate(logs):
                log.write({k: v[i] for k, v in got.items()}, False)
            times.append(time.perf_counter() - t0)
        for log in logs:
            log.close()
    return statistics.median(times)


def compile_all(named: dict) -> dict:
    """{name: compiled} of {name: (jitted, args)}, each compiling while the next is traced (paper.compile_as_lowered)."""
    return dict(zip(named, paper.compile_as_lowered([lambda fn=fn, args=args: fn.lower(*args)
                                                     for fn, args in named.values()])))


def profile_row(overrides, names, seeds, num_envs, repeats, min_bytes, top, breakdown) -> tuple[list[str], dict]:
    configs = row_config(overrides, num_envs, names, seeds)
    hp, keys, eval_keys = paper.program_inputs(configs, range(seeds))
    parts, bind, jitted = programs(configs, seeds)
    cfg = parts.cfg
    init = jax.jit(bind(train.init))
    shapes = jax.eval_shape(init, keys, hp)
    t0 = time.perf_counter()  # what a task compiles: its chunk (with metrics) and its evaluation
    task_programs = compile_all({"chunk": (jax.jit(bind(train.run_chunk), donate_argnums=0), (shapes,)),
                                 "evaluate": (jax.jit(bind(train.evaluate)), (shapes, eval_keys))})
    compile_s = time.perf_counter() - t0
    compiled = compile_all({name: (fn, (shapes,)) for name, fn in jitted.items()}) if breakdown else {}
    hlo = task_programs["chunk"].as_text()
    copies = large_copies(hlo, min_bytes)

    state = init(keys, hp)
    state, metrics = jax.block_until_ready(task_programs["chunk"](state))  # a filled buffer and a warm device
    chunk = lambda s: task_programs["chunk"](s)[0]
    seconds = {}
    seconds["chunk"], state = median_seconds(chunk, state, repeats)
    for name, fn in compiled.items():
        seconds[name], state = median_seconds(fn, state, repeats)
    t1 = time.perf_counter()
    for _ in range(repeats):
        jax.block_until_ready(task_programs["evaluate"](state, eval_keys))
    seconds["one evaluation"] = (time.perf_counter() - t1) / repeats
    seconds["host work per chunk"] = host_seconds(metrics, len(keys), repeats)

    module = re.match(r"HloModule ([\w.\-]+)", hlo).group(1)
    with tempfile.TemporaryDirectory() as trace_dir:
        jax.profiler.start_trace(trace_dir)
        state = jax.block_until_ready(chunk(state))
        jax.profiler.stop_trace()
        profile = jax.profiler.ProfileData.from_file(glob.glob(f"{trace_dir}/**/*.xplane.pb", recursive=True)[0])
        source, events = profile_update.kernel_events(profile, module)
    by_scope, kernels = profile_update.summarise(events, profile_update.op_scopes(hlo, SCOPES), 1)

    evaluations = -(-cfg.num_chunks // cfg.train.eval_every_chunks)
    task = compile_s + cfg.num_chunks * (seconds["chunk"] + seconds["host work per chunk"]) \
        + evaluations * seconds["one evaluation"]
    t = cfg.train
    lines = [f"## {num_envs} envs per run (U = {t.updates_per_iteration}), {len(keys)} runs", "",
             f"Compile: {compile_s:.0f} s for the chunk and the evaluation, concurrently. Projected task: compile + {cfg.num_chunks:,} chunks + host work + {evaluations} "
             f"evaluations = **{task:,.0f} s ({task / 60:.1f} min)**; evaluations {evaluations * seconds['one evaluation']:,.0f} s "
             f"of it ({evaluations * seconds['one evaluation'] / task:.0%}).", "",
             "| part | ms per chunk (evaluation: per call) | share of a chunk |", "|---|---|---|"]
    lines += [f"| {name} | {s * 1e3:,.1f} | {s / seconds['chunk']:.0%} |" for name, s in seconds.items()]
    kernel_us = sum(us for _, us in by_scope.values())
    lines += ["", f"One chunk's kernels: {kernel_us / 1e3:,.1f} ms ({source}).", "",
              "| scope | kernels | ms | share |", "|---|---|---|---|"]
    order = [s for s in (*SCOPES, "other") if s in by_scope] + [s for s in by_scope if s not in (*SCOPES, "other")]
    lines += [f"| {s} | {by_scope[s][0]:,.0f} | {by_scope[s][1] / 1e3:,.2f} | {by_scope[s][1] / kernel_us:.0%} |"
              for s in order]
    lines += ["", f"The {top} largest kernels:", "", "| kernel | scope | calls | ms |", "|---|---|---|---|"]
    lines += [f"| {k[:60]} | {s} | {n:,.0f} | {us / 1e3:,.2f} |" for k, s, n, us in kernels[:top]]
    lines += ["", f"Copies and selects of at least {min_bytes / 1e6:g} MB in the compiled chunk: "
              + (f"{len(copies)}" if copies else "none"), ""]
    lines += [f"- {op} {shape} ({size / 1e6:,.1f} MB): {where}" for op, shape, size, where in copies]
    return lines + [""], {"seconds": seconds, "task": task, "copies": copies}


def main(argv=None):
    p = guard.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("overrides", nargs="*", help="base config, as for paper.py (preset=paper unless another is given)")
    p.add_argument("--num-envs", nargs="+", type=int, default=[80], help="envs per run, one row each")
    p.add_argument("--seeds", type=int, default=10, help="seeds per variant")
    p.add_argument("--variants", nargs="+", default=list(variants.VARIANTS))
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--min-mb", type=float, default=10.0, help="copies and selects listed from this size")
    p.add_argument("--top", type=int, default=12)
    p.add_argument("--breakdown", nargs="*", type=int, default=None,
                   help="the rows (envs per run) that time the parts alone too (default: every row)")
    p.add_argument("--quick", action="store_true", help="CPU smoke run: Pendulum, 2 variants x 1 seed, 8 and 40 envs")
    p.add_argument("--out", default=None)
    args = p.parse_intermixed_args(argv)
    if args.quick:
        args.overrides = ["env=gymnax/Pendulum-v1", "replay.capacity=100000", *args.overrides]
        vars(args).update(num_envs=[8, 40], seeds=1, variants=["ddpg:none", "pddpg:adaptive"], repeats=1)
    try:
        for n in args.num_envs:
            row_config(args.overrides, n, args.variants[:1], 1)  # every row's arguments checked before any compile
    except UsageError as e:
        raise SystemExit(f"error: {e}")
    lines = report.header("profile_grid", f"{len(args.variants)} variants x {args.seeds} seeds, overrides: "
                          f"{' '.join(args.overrides) or 'none'}; every program of a row compiled before it is timed")
    results = {}
    for n in args.num_envs:
        breakdown = args.breakdown is None or n in args.breakdown
        section, results[n] = profile_row(args.overrides, args.variants, args.seeds, n, args.repeats,
                                          args.min_mb * 1e6, args.top, breakdown)
        print("\n".join(section), flush=True)
        lines += section
        report.write(args.out, lines)  # after every row: a call cut short keeps the rows done
    return results


if __name__ == "__main__":
    main()

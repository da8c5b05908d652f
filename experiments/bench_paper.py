"""How long does the paper's experiment take? Times `preset=paper` training (one chunk = one epoch of
2,000 env steps per run) with several runs vmapped in one program, and projects a task's grid.

    python experiments/bench_paper.py --envs hopper --runs 5 40 --variants pddpg:adaptive:cumsum ddpg:adaptive \
        --out experiments/results/paper_speed.md

A variant is algo:noise[:replay method]. Each row is one compiled program of `runs` vmapped runs
(seeds) of one variant, timed as the median of --repeats chunks after a warm-up chunk; the programs
are compiled concurrently first (XLA compiles without the GIL). "8 programs" projects the grid of
2 algorithms x 4 noises, each variant its own program of `runs` seeds, one after another.
"""
from __future__ import annotations

import pddpg_jax.commands.guard  # noqa: F401  first: a bad environment (MUJOCO_GL) is one line, not a traceback

import argparse
import concurrent.futures
import statistics
import time

import jax

import pddpg_jax as pj
import report
from pddpg_jax.cli_config import compose, split


def paper_config(env: str, variant: str, extra=()) -> pj.Config:
    algo, noise, *method = variant.split(":")
    overrides = [f"env={env}", "preset=paper", f"noise={noise}", f"algo={algo}", *extra]
    return split(compose(overrides + [f"replay.method={m}" for m in method]))[0]


def compile_program(cfg: pj.Config, runs: int):
    """(compiled init, compiled run_chunk, keys, compile seconds) for `runs` vmapped runs."""
    t0 = time.perf_counter()
    trainer = pj.make_trainer(cfg)
    keys = jax.random.split(jax.random.PRNGKey(0), runs)
    init = jax.jit(jax.vmap(trainer.init)).lower(keys).compile()
    state = jax.eval_shape(jax.vmap(trainer.init), keys)
    run_chunk = jax.jit(jax.vmap(trainer.run_chunk), donate_argnums=0).lower(state).compile()
    return init, run_chunk, keys, time.perf_counter() - t0


def seconds_per_chunk(init, run_chunk, keys, repeats: int) -> float:
    state, metrics = jax.block_until_ready(run_chunk(init(keys)))  # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        state, metrics = jax.block_until_ready(run_chunk(state))
        times.append(time.perf_counter() - t0)
    assert bool(metrics["finite"].all()), "non-finite training"
    return statistics.median(times)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--envs", nargs="+", default=["hopper"])
    p.add_argument("--runs", nargs="+", type=int, default=[5, 40])
    p.add_argument("--variants", nargs="+", default=["pddpg:adaptive"], help="algo:noise[:replay method]")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--workers", type=int, default=8, help="programs compiled at once")
    p.add_argument("--set", nargs="*", default=[], help="more key=value overrides (e.g. a small replay.capacity)")
    p.add_argument("--out", default=None)
    args = p.parse_args(argv)
    lines = [*report.header("bench_paper", "preset=paper; one chunk = one epoch (2,000 env steps) of every run"),
             "| env | variant | runs vmapped | compile s | ms per epoch (all runs) | updates/s per run | "
             "1,000 epochs, s | 8 programs like it, min |", "|---|---|---|---|---|---|---|---|"]
    print("\n".join(lines), flush=True)
    jobs = [(env, variant, runs) for env in args.envs for variant in args.variants for runs in args.runs]
    configs = [paper_config(env, variant, args.set) for env, variant, _ in jobs]  # Hydra: one at a time
    with concurrent.futures.ThreadPoolExecutor(args.workers) as pool:
        programs = list(pool.map(lambda i: compile_program(configs[i], jobs[i][2]), range(len(jobs))))
    for (env, variant, runs), cfg, (init, run_chunk, keys, compile_s) in zip(jobs, configs, programs):
        updates_per_epoch = cfg.train.iterations_per_chunk * cfg.train.updates_per_iteration
        seconds = seconds_per_chunk(init, run_chunk, keys, args.repeats)
        lines.append(f"| {env} | {variant} | {runs} | {compile_s:.0f} | {seconds * 1e3:.1f} | "
                     f"{updates_per_epoch / seconds:,.0f} | {seconds * 1000:,.0f} | {8 * seconds * 1000 / 60:.1f} |")
        print(lines[-1], flush=True)
    report.write(args.out, lines)


if __name__ == "__main__":
    main()

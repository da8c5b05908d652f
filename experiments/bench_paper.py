"""How long does the paper's grid take? Times one task's grid program under `preset=paper`: all 8
variants ({DDPG, PDDPG} x {none, gaussian, ou, adaptive}) x S seeds in one compiled program (a grid:
each run traced with its variant's own noise and replay), one chunk = one epoch of 2,000 env steps of
every run.

    python experiments/bench_paper.py --envs hopper/8,16,40,80 halfcheetah humanoid:2,5 --seeds 5 10 20 \
        --out experiments/results/paper_speed.md

An env may name its own seed counts (`humanoid:2,5`; the others use --seeds) and its own envs per
run (`hopper:10/8,16,40,80`; the others use --num-envs, default the preset's 80). N envs per run
keep baselines' 0.5 updates per env step (U = N / 2) and one chunk = one epoch (2000 / N
iterations); with the preset's per-episode perturbations (noise.perturbed_copy=false) N changes only how
the same updates are batched. Every row's program is compiled first, --workers at a time (its compile
seconds are wall-clock with others compiling beside it: an upper bound of its own); once all have
compiled, each runs a warm-up epoch and times the median of --repeats epochs, one program at a time
with nothing compiling beside it, and projects the whole task: compile + 1,000 epochs. A row whose training state would not
fit the device's memory is reported as such, not run. `--variants` limits the grid (e.g. one variant
for a single-variant program's speed: `--single pddpg:adaptive`). `--set` adds overrides.
"""
from __future__ import annotations

from pddpg_jax import guard  # first: a bad environment (MUJOCO_GL) is one line, not a traceback

import argparse
import concurrent.futures
import statistics
import time

import jax
import numpy as np

import pddpg_jax as pj
import report
from pddpg_jax import variants as variants_lib
from pddpg_jax.cli_config import compose, split


def paper_config(env: str, extra=(), num_envs: int | None = None) -> pj.Config:
    cfg = split(compose([f"env={env}", "preset=paper", *extra]))[0]
    return cfg if num_envs is None else with_num_envs(cfg, num_envs)


def with_num_envs(cfg: pj.Config, num_envs: int) -> pj.Config:
    """cfg with `num_envs` envs per run, U = num_envs / 2 updates per step (baselines' 50 per 100 env
    steps) and one chunk still one epoch."""
    epoch = cfg.train.epoch_steps
    if num_envs % 2 or epoch % num_envs:
        raise SystemExit(f"error: envs per run {num_envs} must be even and divide an epoch ({epoch} env steps)")
    return cfg.replace(train={"num_envs": num_envs, "updates_per_iteration": num_envs // 2,
                              "iterations_per_chunk": epoch // num_envs})


def parse_env(item: str, seeds: list[int], num_envs: list[int] | None):
    """(env, its seed counts, its envs per run: None for the preset's) of "env[:S,S][/N,N]"."""
    item, _, own_envs = item.partition("/")
    env, _, own_seeds = item.partition(":")
    seeds = [int(k) for k in own_seeds.split(",")] if own_seeds else seeds
    sizes = [int(n) for n in own_envs.split(",")] if own_envs else (num_envs or [None])
    return env, seeds, sizes


def tree_bytes(tree) -> int:
    return sum(int(np.prod(x.shape)) * x.dtype.itemsize for x in jax.tree.leaves(tree))


def state_bytes(trainer, keys, hp) -> int:
    return tree_bytes(jax.eval_shape(trainer.init, keys, hp))


def device_bytes() -> int | None:
    stats = jax.devices()[0].memory_stats() or {}
    return stats.get("bytes_limit")


def program(cfg: pj.Config, names, seeds: int, single: bool):
    """(trainer, keys, hparams) of the grid program (or, single, of names[0]'s own program vmapped over its
    seeds): trainer.init(keys, hp) and trainer.run_chunk(state) take and give every run."""
    if single:
        cfg = variants_lib.variant_config(cfg, names[0])
        one = pj.make_trainer(cfg)
        trainer = one._replace(init=jax.vmap(one.init), run_chunk=jax.vmap(one.run_chunk))
        hp = jax.tree.map(lambda x: np.stack([x] * seeds), pj.hyperparams(cfg))
        return trainer, jax.random.split(jax.random.PRNGKey(0), seeds), hp
    trainer = pj.make_trainer(cfg, variants=variants_lib.runs_of(names, seeds))
    hp = variants_lib.grid_hyperparams(cfg, names, seeds)
    return trainer, jax.random.split(jax.random.PRNGKey(0), len(names) * seeds), hp


def compile_row(trainer, keys, hp):
    """(compiled init, compiled run_chunk, compile seconds)."""
    t0 = time.perf_counter()
    init = jax.jit(trainer.init).lower(keys, hp).compile()
    shapes = jax.eval_shape(trainer.init, keys, hp)
    run_chunk = jax.jit(trainer.run_chunk, donate_argnums=0).lower(shapes).compile()
    return init, run_chunk, time.perf_counter() - t0


def seconds_per_chunk(init, run_chunk, keys, hp, repeats: int) -> float:
    """The median seconds of a chunk, after a warm-up chunk."""
    state, metrics = jax.block_until_ready(run_chunk(init(keys, hp)))  # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        state, metrics = jax.block_until_ready(run_chunk(state))
        times.append(time.perf_counter() - t0)
    assert bool(np.all(metrics["finite"])), "non-finite training"
    return statistics.median(times)


def memory_table(args, cards: list[float]) -> None:
    """Per env: the grid's training state per run (replay buffers, networks, env states...), the part
    of it that keeps the true final obs of ended episodes apart (pddpg_jax.obs_once), and how many
    seeds of each of the 8 variants fit 90% of each card (nothing is compiled or run)."""
    lines = [*report.header("bench_paper --memory", "preset=paper; the training state of one run of the grid program "
                            "(eval_shape: nothing allocated; shapes, computed on the CPU). The replay stores each obs "
                            "once; 'final obs' is what that takes besides the ring: the rows that keep ended episodes' "
                            "last obs (replay.final_obs_every), each slot's row index and the newest num_envs "
                            "next obs, included in the state"),
             "| env | obs size | state per run, GB | final obs, GB | "
             + " | ".join(f"seeds per variant in {c:.0f} GB" for c in cards) + " |",
             "|---|---|---|---|" + "---|" * len(cards)]
    for item in args.envs:
        env, _, sizes = parse_env(item, [1], args.num_envs)
        trainer, keys, hp = program(paper_config(env, args.set, sizes[0]), args.variants, 1, args.single)
        shapes = jax.eval_shape(trainer.init, keys, hp)
        replays = shapes.replay if isinstance(shapes.replay, tuple) else (shapes.replay,)
        per_run = tree_bytes(shapes) / len(keys)
        finals = sum(tree_bytes(r.next_obs) for r in replays) / len(keys)
        fits = [int(0.9 * c * 1e9 // (per_run * len(args.variants))) for c in cards]
        lines.append(f"| {env} | {replays[0].storage['obs'].shape[-1]} | {per_run / 1e9:.2f} | {finals / 1e9:.2f} | "
                     + " | ".join(map(str, fits)) + " |")
        print(lines[-1], flush=True)
    report.write(args.out, lines)


def main(argv=None):
    p = guard.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--envs", nargs="+", default=["hopper"],
                   help="env, env:S,S (its own seeds per variant), env/N,N or env:S,S/N,N (its own envs per run)")
    p.add_argument("--seeds", nargs="+", type=int, default=[5, 10, 20], help="seeds per variant")
    p.add_argument("--num-envs", nargs="+", type=int, default=None,
                   help="envs per run, each with U = N/2 updates per step (default: the preset's)")
    p.add_argument("--variants", nargs="+", default=list(variants_lib.VARIANTS), help="algo:noise")
    p.add_argument("--single", action="store_true", help="time --variants[0]'s own program instead of the grid's")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--workers", type=int, default=8, help="programs compiled at once (XLA compiles without the GIL)")
    p.add_argument("--set", nargs="*", default=[], help="more key=value overrides (e.g. replay.method=cumsum)")
    p.add_argument("--memory", nargs="*", type=float, metavar="GB",
                   help="no timing: each env's training state per run, and the seeds per variant that fit cards of "
                        "these sizes (default 78 and 139 GB: an H100, an H200)")
    p.add_argument("--out", default=None)
    args = p.parse_args(argv)
    if args.memory is not None:
        return memory_table(args, args.memory or [78.0, 139.0])
    lines = [*report.header("bench_paper", "preset=paper; one chunk = one epoch (2,000 env steps of every run); "
                            "a task = 1,000 epochs", f"overrides: {' '.join(args.set) or 'none'}"),
             "| env | program | envs per run (U) | a held copy's age at episode end, updates | runs vmapped | state GB | "
             "compile s | ms per epoch | updates/s per run | projected task, s (compile + 1,000 epochs) |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    print("\n".join(lines), flush=True)
    limit = device_bytes()
    rows = []  # (env, what, trainer, keys, hp, bytes): every program that fits, built first (Hydra: one at a time)
    for item in args.envs:
        env, seed_counts, sizes = parse_env(item, args.seeds, args.num_envs)
        for num_envs in sizes:
            cfg = paper_config(env, args.set, num_envs)
            t = cfg.train
            lag = f"{t.num_envs} ({t.updates_per_iteration}) | {cfg.env.episode_length * t.updates_per_iteration:,}"
            for seeds in seed_counts:
                trainer, keys, hp = program(cfg, args.variants, seeds, args.single)
                what = f"{args.variants[0]} alone" if args.single else f"grid of {len(args.variants)} variants x {seeds} seeds"
                rows.append((env, f"{what} | {lag}", trainer, keys, hp, state_bytes(trainer, keys, hp)))
    fits = lambda size: limit is None or size <= 0.9 * limit
    with concurrent.futures.ThreadPoolExecutor(args.workers) as pool:
        compiled = [pool.submit(compile_row, trainer, keys, hp) if fits(size) else None
                    for _, _, trainer, keys, hp, size in rows]
        # Every program compiled before any is timed: a timed program shares the host with no compile.
        compiled = [None if job is None else job.result() for job in compiled]
        for i, (env, what, trainer, keys, hp, size) in enumerate(rows):
            job, compiled[i] = compiled[i], None
            row = f"| {env} | {what} | {len(keys)} | {size / 1e9:.1f} |"
            if job is None:
                lines.append(f"{row} does not fit ({limit / 1e9:.0f} GB) | | | |")
            else:
                init, run_chunk, compile_s = job
                seconds = seconds_per_chunk(init, run_chunk, keys, hp, args.repeats)
                updates = trainer.config.train.iterations_per_chunk * trainer.config.train.updates_per_iteration
                lines.append(f"{row} {compile_s:.0f} | {seconds * 1e3:.1f} | {updates / seconds:,.0f} | "
                             f"{compile_s + 1000 * seconds:,.0f} |")
                del init, run_chunk, job  # frees the program's device memory before the next row runs
            print(lines[-1], flush=True)
            report.write(args.out, lines)  # after every row: a call cut short keeps the rows done
    report.write(args.out, lines)


if __name__ == "__main__":
    main()

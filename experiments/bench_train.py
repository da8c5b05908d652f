"""Training-throughput benchmark: raw MJX stepping vs. the full fused PDDPG loop, in one process.

Sections (all by default):
  env    raw env steps/s with random actions, lax.scan of --steps steps, per env and num_envs
  train  full PDDPG iterations (act, store, U updates) per env, num_envs and U; ratio to raw
  ratio  cost of one update, PDDPG (sum tree) vs DDPG (uniform), from chunks with U=16 and U=0
  seeds  1, 8, 32 vmapped seeds x 1024 envs: wall time per chunk relative to one seed

    python experiments/bench_train.py --out experiments/results/train_bench.md
    python experiments/bench_train.py --quick            # tiny CPU smoke run of every section

Each timing is the median of --repeats runs of one jitted call after a warm-up (compile) call.
"""
from __future__ import annotations

import argparse
import datetime
import statistics
import subprocess
import sys
import time

import jax
import jax.numpy as jnp

import pddpg_jax as pj
from pddpg_jax import envs


def timed(fn, *args, repeats=3):
    """Median seconds of fn(*args) after one warm-up call; fn must return its new first arg."""
    t0 = time.perf_counter()
    out = jax.block_until_ready(fn(*args))
    compile_s = time.perf_counter() - t0
    times = []
    for _ in range(repeats):
        args = (out[0],) + args[1:] if isinstance(out, tuple) else args
        t0 = time.perf_counter()
        out = jax.block_until_ready(fn(*args))
        times.append(time.perf_counter() - t0)
    return statistics.median(times), compile_s


def raw_env_rate(name, num_envs, steps, repeats, episode_length=1000):
    base = envs.make_env(name)
    env = envs.vectorize(base, num_envs, episode_length)
    low, high = envs.action_bounds(base)

    @jax.jit
    def rollout(state, key):
        def step(state, k):
            a = jax.random.uniform(k, (num_envs, base.action_size), minval=-1.0, maxval=1.0)
            return env.step(state, envs.to_env_action(a, low, high)), None
        state, _ = jax.lax.scan(step, state, jax.random.split(key, steps))
        return state

    state = jax.jit(env.reset)(jax.random.PRNGKey(0))
    fn = lambda s, k: (rollout(s, k), k)
    seconds, compile_s = timed(fn, state, jax.random.PRNGKey(1), repeats=repeats)
    return num_envs * steps / seconds, seconds / steps, compile_s


def make_config(name, num_envs, updates, steps, batch, capacity, prioritized=True, noise="adaptive"):
    return pj.Config(
        env=pj.EnvConfig(name=name),
        noise=pj.NoiseConfig(kind=noise),
        replay=pj.ReplayConfig(prioritized=prioritized, capacity=capacity),
        train=pj.TrainConfig(num_envs=num_envs, updates_per_iteration=updates, batch_size=batch,
                             learning_starts=0, iterations_per_chunk=steps, total_steps=num_envs * steps * 10))


def chunk_seconds(cfg, repeats, seeds=None):
    """Median wall time of one run_chunk (or of vmapped run_chunk over `seeds` seeds)."""
    trainer = pj.make_trainer(cfg)
    if seeds is None:
        state = jax.jit(trainer.init)(jax.random.PRNGKey(0))
        run = jax.jit(trainer.run_chunk, donate_argnums=0)
    else:
        state = jax.jit(jax.vmap(trainer.init))(jax.random.split(jax.random.PRNGKey(0), seeds))
        run = jax.jit(jax.vmap(trainer.run_chunk), donate_argnums=0)
    return timed(run, state, repeats=repeats)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--section", nargs="+", default=["env", "train", "ratio", "seeds"],
                   choices=["env", "train", "ratio", "seeds"])
    p.add_argument("--envs", nargs="+", default=["ant", "halfcheetah", "humanoid"])
    p.add_argument("--sizes", nargs="+", type=int, default=[1024, 4096, 16384, 32768])
    p.add_argument("--train-sizes", nargs="+", type=int, default=None,
                   help="num_envs for the train section (default: --sizes for the first env, 4096 for others)")
    p.add_argument("--updates", nargs="+", type=int, default=[1, 4, 16])
    p.add_argument("--seeds", nargs="+", type=int, default=[1, 8, 32])
    p.add_argument("--steps", type=int, default=50, help="iterations per timed call")
    p.add_argument("--batch", type=int, default=4096)
    p.add_argument("--capacity", type=int, default=2**20)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--out", default=None, help="also write the markdown report here")
    p.add_argument("--quick", action="store_true", help="tiny sizes on the `fast` env (CPU smoke test)")
    args = p.parse_args()
    if args.quick:
        args.envs, args.sizes, args.updates, args.seeds = ["fast"], [8, 16], [1, 4], [1, 2]
        args.steps, args.batch, args.capacity, args.repeats = 5, 32, 1024, 1

    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    except OSError:
        commit = "unknown"
    lines = [f"# bench_train: {datetime.date.today()}, commit {commit or 'unknown'}",
             f"device: {jax.devices()[0].device_kind} ({jax.default_backend()}), jax {jax.__version__}",
             f"command: python {' '.join(sys.argv)}", ""]
    print("\n".join(lines), flush=True)
    raw = {}

    if "env" in args.section:
        lines += ["## Raw env stepping (random actions)", "",
                  "| env | num_envs | env steps/s | ms per vectorised step | compile s |", "|---|---|---|---|---|"]
        for name in args.envs:
            for n in args.sizes:
                rate, per_step, comp = raw_env_rate(name, n, args.steps, args.repeats)
                raw[(name, n)] = rate
                lines.append(f"| {name} | {n} | {rate:,.0f} | {per_step * 1e3:.2f} | {comp:.1f} |")
                print(lines[-1], flush=True)
        lines.append("")

    if "train" in args.section:
        lines += ["## Full PDDPG training (adaptive parameter noise, batch %d)" % args.batch, "",
                  "| env | num_envs | U | env steps/s | updates/s | ms per iteration | vs raw | compile s |",
                  "|---|---|---|---|---|---|---|---|"]
        for i, name in enumerate(args.envs):
            sizes = args.train_sizes or (args.sizes if i == 0 else [s for s in args.sizes if s == 4096] or args.sizes[:1])
            for n in sizes:
                for u in (args.updates if i == 0 else [u for u in args.updates if u == 4] or args.updates[:1]):
                    cfg = make_config(name, n, u, args.steps, args.batch, args.capacity)
                    seconds, comp = chunk_seconds(cfg, args.repeats)
                    rate = n * args.steps / seconds
                    if (name, n) not in raw:
                        raw[(name, n)] = raw_env_rate(name, n, args.steps, args.repeats)[0]
                    lines.append(f"| {name} | {n} | {u} | {rate:,.0f} | {u * args.steps / seconds:,.0f} | "
                                 f"{seconds / args.steps * 1e3:.2f} | {rate / raw[(name, n)]:.2f} | {comp:.1f} |")
                    print(lines[-1], flush=True)
        lines.append("")

    if "ratio" in args.section:
        name, n = args.envs[0], 1024 if not args.quick else args.sizes[0]
        u_hi = max(args.updates) if args.quick else 16
        per_update = {}
        for label, prioritized in (("PDDPG", True), ("DDPG", False)):
            t_hi, _ = chunk_seconds(make_config(name, n, u_hi, args.steps, args.batch, args.capacity, prioritized), args.repeats)
            t_lo, _ = chunk_seconds(make_config(name, n, 0, args.steps, args.batch, args.capacity, prioritized), args.repeats)
            per_update[label] = (t_hi - t_lo) / (u_hi * args.steps)
        lines += [f"## Cost of one update ({name}, {n} envs, batch {args.batch}, from U={u_hi} minus U=0)", "",
                  "| PDDPG ms/update | DDPG ms/update | PDDPG / DDPG |", "|---|---|---|",
                  f"| {per_update['PDDPG'] * 1e3:.3f} | {per_update['DDPG'] * 1e3:.3f} | "
                  f"{per_update['PDDPG'] / per_update['DDPG']:.2f} |", ""]
        print("\n".join(lines[-5:]), flush=True)

    if "seeds" in args.section:
        name, n = args.envs[0], 1024 if not args.quick else args.sizes[0]
        lines += [f"## Vmapped seeds ({name}, {n} envs per seed, U=4, capacity {args.capacity // 4} per seed)", "",
                  "| seeds | s per chunk | env steps/s (all seeds) | wall time vs 1 seed |", "|---|---|---|---|"]
        base = None
        for s in args.seeds:
            cfg = make_config(name, n, 4 if not args.quick else 1, args.steps, args.batch, args.capacity // 4)
            seconds, _ = chunk_seconds(cfg, args.repeats, seeds=s)
            base = base or seconds
            lines.append(f"| {s} | {seconds:.3f} | {s * n * args.steps / seconds:,.0f} | {seconds / base:.2f} |")
            print(lines[-1], flush=True)
        lines.append("")

    report = "\n".join(lines)
    print("\n" + report)
    if args.out:
        with open(args.out, "w") as f:
            f.write(report + "\n")


if __name__ == "__main__":
    main()

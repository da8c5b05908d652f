"""Training-throughput benchmark: raw MJX stepping vs. the full fused PDDPG loop, in one process.

Sections (all by default):
  env    raw env steps/s with random actions, lax.scan of --steps steps, per env and num_envs
         (with --reset fresh ahead: per auto-reset mode too, side by side)
  train  full PDDPG iterations (act, store, U updates) per env, num_envs (--train-sizes) and U; ratio to raw
  ratio  cost of one update, PDDPG (prioritized, cumsum) vs DDPG (uniform), from chunks with U=16 and U=0
  seeds  1, 8, 32 vmapped seeds x 1024 envs: wall time per chunk relative to one seed

    python experiments/bench_train.py --out experiments/results/train_bench.md
    python experiments/bench_train.py --quick            # tiny CPU smoke run of every section
    python experiments/bench_train.py --section env --envs ant humanoid --sizes 1024 32768 --reset fresh ahead

The programs are compiled --workers at a time, concurrently in a thread pool (XLA compiles without
the GIL), since compiling a dozen MJX training loops one by one takes longer than timing them; each
batch is timed, one program after another on an otherwise idle device, before the next is compiled,
so a run stopped at a time limit still logs what it timed ("timed ..." lines). Each timing is the
median of --repeats calls of one compiled program after a warm-up call.
"""
from __future__ import annotations

from pddpg_jax import guard  # first: a bad environment (MUJOCO_GL) is one line, not a traceback

import argparse
import json
import os

import jax

import pddpg_jax as pj
import report
from bench_common import Job, compile_all, seconds_per_call
from pddpg_jax import envs
from pddpg_jax.networks import to_env_action


def raw_env_job(name, num_envs, steps, solver=(0, 0), episode_length=1000, reset=None) -> Job:
    """reset: an envs.RESET_MODES mode, or None for vectorize's default."""
    base = envs.make_env(name, "mjx", *solver)
    env = envs.vectorize(base, num_envs, episode_length, **({} if reset is None else {"reset": reset}))
    low, high = envs.action_bounds(base)

    def rollout(carry):
        state, key = carry
        def step(state, k):
            a = jax.random.uniform(k, (num_envs, base.action_size), minval=-1.0, maxval=1.0)
            return env.step(state, to_env_action(a, low, high)), None
        key, k = jax.random.split(key)
        state, _ = jax.lax.scan(step, state, jax.random.split(k, steps))
        return state, key

    init = jax.jit(lambda key: (env.reset(key), jax.random.fold_in(key, 1)))
    return Job(("env", name, num_envs, reset), jax.jit(rollout, donate_argnums=0), init, (jax.random.PRNGKey(0),))


def make_config(name, num_envs, updates, steps, batch, capacity, prioritized=True, noise="adaptive", solver=(0, 0)):
    return pj.Config(
        env=pj.EnvConfig(name=name, solver_iterations=solver[0], ls_iterations=solver[1]),
        noise=pj.NoiseConfig(kind=noise),
        replay=pj.ReplayConfig(prioritized=prioritized, capacity=capacity),
        train=pj.TrainConfig(num_envs=num_envs, updates_per_iteration=updates, batch_size=batch,
                             learning_starts=0, iterations_per_chunk=steps, total_steps=num_envs * steps * 10))


def chunk_job(label, cfg, seeds=None, **trainer_args) -> Job:
    """One run_chunk (or a vmapped run_chunk over `seeds` seeds); the metrics are dropped. trainer_args:
    make_trainer's (a learner=...)."""
    trainer = pj.make_trainer(cfg, **trainer_args)
    key = jax.random.PRNGKey(0)
    init, run = trainer.init, trainer.run_chunk
    if seeds is not None:
        init, run, key = jax.vmap(init), jax.vmap(run), jax.random.split(key, seeds)
    return Job(label, jax.jit(lambda s: run(s)[0], donate_argnums=0), jax.jit(init), (key,))


def main():
    p = guard.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--section", nargs="+", default=["env", "train", "ratio", "seeds"],
                   choices=["env", "train", "ratio", "seeds"])
    p.add_argument("--envs", nargs="+", default=["ant", "halfcheetah", "humanoid"])
    p.add_argument("--sizes", nargs="+", type=int, default=[1024, 4096, 16384, 32768])
    p.add_argument("--train-sizes", nargs="+", type=int, default=None,
                   help="num_envs for the train section (default: --sizes)")
    p.add_argument("--updates", nargs="+", type=int, default=[1, 4, 16])
    p.add_argument("--seeds", nargs="+", type=int, default=[1, 8, 32])
    p.add_argument("--steps", type=int, default=50, help="iterations per timed call")
    p.add_argument("--batch", type=int, default=4096)
    p.add_argument("--capacity", type=int, default=2**20)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--solver", nargs=2, type=int, default=[0, 0], metavar=("ITERATIONS", "LS_ITERATIONS"),
                   help="MJX constraint solver settings for every env (0 0: each env's own)")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="concurrent compilations")
    p.add_argument("--reset", nargs="+", default=None, choices=envs.RESET_MODES,
                   help="env section: time raw stepping under each of these auto-reset modes, side by side "
                        "(default: vectorize's default only)")
    p.add_argument("--out", default=None, help="also write the markdown report here")
    p.add_argument("--json", default=None, help="also write the env and train rows here, as JSON records")
    p.add_argument("--quick", action="store_true", help="tiny sizes on the `fast` env (CPU smoke test)")
    args = p.parse_args()
    if args.quick:
        args.envs, args.sizes, args.updates, args.seeds = ["fast"], [8, 16], [1, 4], [1, 2]
        args.steps, args.batch, args.capacity, args.repeats = 5, 32, 1024, 1

    lines = report.header("bench_train", *([f"solver: {args.solver[0]} iterations, {args.solver[1]} line-search "
                                             "steps (not the envs' own)"] if any(args.solver) else []))
    records = []  # the same numbers as data, for --json
    print("\n".join(lines), flush=True)

    # Every program of the run, keyed by label.
    small = args.sizes[0] if args.quick else 1024
    u_hi = max(args.updates) if args.quick else 16
    jobs: dict[tuple, Job] = {}

    def add_chunk(label, cfg, seeds=None):  # sections share some programs: build each once
        if label not in jobs:
            jobs[label] = chunk_job(label, cfg, seeds)

    train_grid = [(name, n, u) for name in args.envs for n in args.train_sizes or args.sizes for u in args.updates]
    solver = tuple(args.solver)
    if "env" in args.section or "train" in args.section:
        modes = args.reset or [None]
        env_sizes = {(name, n, m) for name in args.envs for n in args.sizes for m in modes} if "env" in args.section else set()
        env_sizes |= {(name, n, None) for name, n, _ in train_grid} if "train" in args.section else set()
        for name, n, m in sorted(env_sizes, key=lambda x: (args.envs.index(x[0]), x[1], (modes + [None]).index(x[2]))):
            jobs[("env", name, n, m)] = raw_env_job(name, n, args.steps, solver, reset=m)
    if "train" in args.section:
        for name, n, u in train_grid:
            add_chunk(("train", name, n, u, True), make_config(name, n, u, args.steps, args.batch, args.capacity, solver=solver))
    if "ratio" in args.section:
        for prioritized in (True, False):
            for u in (u_hi, 0):
                cfg = make_config(args.envs[0], small, u, args.steps, args.batch, args.capacity, prioritized)
                add_chunk(("train", args.envs[0], small, u, prioritized), cfg)
    if "seeds" in args.section:
        for s in args.seeds:
            cfg = make_config(args.envs[0], small, 4 if not args.quick else 1, args.steps, args.batch, args.capacity // 4)
            add_chunk(("seeds", s), cfg, seeds=s)
    measured = {}
    def time_of(label):
        if label not in measured:
            measured[label] = seconds_per_call(jobs[label], args.repeats)
            print(f"timed {label}: {measured[label] * 1e3:.2f} ms per call", flush=True)
        return measured[label]

    labels = list(jobs)
    for start in range(0, len(labels), args.workers):
        batch = [jobs[label] for label in labels[start:start + args.workers]]
        compile_all(batch, args.workers)
        for job in batch:
            time_of(job.label)
            job.compiled = job.compiled_init = job.lowered = job.lowered_init = None  # frees host and device memory

    if "env" in args.section:
        if not args.reset:
            lines += ["## Raw env stepping (random actions)", "",
                      "| env | num_envs | env steps/s | ms per vectorised step | compile s |", "|---|---|---|---|---|"]
        else:  # the same table with the mode, and each rate relative to the first mode's
            lines += ["## Raw env stepping (random actions) by auto-reset mode", "",
                      f"| env | num_envs | reset | env steps/s | ms per vectorised step | compile s | rate vs {args.reset[0]} |",
                      "|---|---|---|---|---|---|---|"]
        for label in [l for l in jobs if l[0] == "env" and l[3] in (args.reset or [None])]:
            _, name, n, m = label
            seconds = time_of(label)
            records.append({"section": "env", "env": name, "num_envs": n, "reset": m,
                            "env_steps_per_s": n * args.steps / seconds, "ms_per_step": seconds / args.steps * 1e3})
            cells = f"| {name} | {n} | " + (f"{m} | " if args.reset else "")
            lines.append(cells + f"{n * args.steps / seconds:,.0f} | {seconds / args.steps * 1e3:.2f} | "
                         f"{jobs[label].compile_s:.1f} |" +
                         (f" {time_of(('env', name, n, args.reset[0])) / seconds:.2f} |" if args.reset else ""))
            print(lines[-1], flush=True)
        lines.append("")

    if "train" in args.section:
        lines += ["## Full PDDPG training (adaptive parameter noise, batch %d)" % args.batch, "",
                  "| env | num_envs | U | env steps/s | updates/s | ms per iteration | vs raw | compile s |",
                  "|---|---|---|---|---|---|---|---|"]
        for name, n, u in train_grid:
            label = ("train", name, n, u, True)
            seconds, raw = time_of(label), time_of(("env", name, n, None))
            records.append({"section": "train", "env": name, "num_envs": n, "updates": u,
                            "env_steps_per_s": n * args.steps / seconds, "ms_per_iteration": seconds / args.steps * 1e3})
            lines.append(f"| {name} | {n} | {u} | {n * args.steps / seconds:,.0f} | {u * args.steps / seconds:,.0f} | "
                         f"{seconds / args.steps * 1e3:.2f} | {raw / seconds:.2f} | {jobs[label].compile_s:.1f} |")
            print(lines[-1], flush=True)
        lines.append("")

    if "ratio" in args.section:
        name = args.envs[0]
        per_update = {label: (time_of(("train", name, small, u_hi, p)) - time_of(("train", name, small, 0, p)))
                      / (u_hi * args.steps) for label, p in (("PDDPG", True), ("DDPG", False))}
        lines += [f"## Cost of one update ({name}, {small} envs, batch {args.batch}, from U={u_hi} minus U=0)", "",
                  "| PDDPG ms/update | DDPG ms/update | PDDPG / DDPG |", "|---|---|---|",
                  f"| {per_update['PDDPG'] * 1e3:.3f} | {per_update['DDPG'] * 1e3:.3f} | "
                  f"{per_update['PDDPG'] / per_update['DDPG']:.2f} |", ""]
        print("\n".join(lines[-5:]), flush=True)

    if "seeds" in args.section:
        name = args.envs[0]
        lines += [f"## Vmapped seeds ({name}, {small} envs per seed, U=4, capacity {args.capacity // 4} per seed)", "",
                  "| seeds | s per chunk | env steps/s (all seeds) | wall time vs 1 seed |", "|---|---|---|---|"]
        base = None
        for s in args.seeds:
            seconds = time_of(("seeds", s))
            base = base or seconds
            lines.append(f"| {s} | {seconds:.3f} | {s * small * args.steps / seconds:,.0f} | {seconds / base:.2f} |")
            print(lines[-1], flush=True)
        lines.append("")

    print("\n" + "\n".join(lines))
    report.write(args.out, lines)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(records, f, indent=1)


if __name__ == "__main__":
    main()

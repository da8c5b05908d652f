"""Does a run inside the grid pay only for its own variant? The grid's chunk against the eight
single-variant programs' chunks, side by side in one process: each program compiled first, then
--rounds rounds that time one chunk of each in turn (interleaved, so a busy machine slows all alike),
and the ratio of the medians: grid / sum of the singles. A grid whose runs computed every variant's
sampler and noise would cost about as many times more as the variants' parts add up to.

    python experiments/grid_cost.py --out experiments/results/grid_cost.md
    python experiments/grid_cost.py env=gymnax/Pendulum-v1 train.num_envs=16 --seeds 2
"""
from __future__ import annotations

from pddpg_jax import guard  # first: a bad environment (MUJOCO_GL) is one line, not a traceback

import argparse
import statistics
import time

import jax

import paper
import report
from pddpg_jax import variants

DEFAULTS = ["env=gymnax/Pendulum-v1", "train.num_envs=8", "train.updates_per_iteration=4",
            "train.iterations_per_chunk=25", "replay.capacity=100000", "train.total_steps=1000000"]


def compiled(trainer, keys, hp):
    """(state after one chunk, the compiled chunk): the buffers hold a chunk's transitions when timing starts."""
    state = jax.jit(trainer.init)(keys, hp)
    chunk = jax.jit(lambda s: trainer.run_chunk(s)[0], donate_argnums=0).lower(state).compile()
    return jax.block_until_ready(chunk(state)), chunk


def main(argv=None):
    p = guard.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("overrides", nargs="*", help=f"base config as for paper.py (default: {' '.join(DEFAULTS)})")
    p.add_argument("--seeds", type=int, default=1, help="seeds per variant: the singles are grids of one variant")
    p.add_argument("--rounds", type=int, default=7)
    p.add_argument("--out", default=None)
    args = p.parse_intermixed_args(argv)
    overrides = args.overrides or DEFAULTS
    names, seeds = list(variants.VARIANTS), range(args.seeds)
    configs = paper.variant_configs(overrides, names, args.seeds)
    hp, keys, _ = paper.program_inputs(configs, seeds)
    programs = {"grid": compiled(paper.grid_trainer(configs, seeds), keys, hp)}
    for i, name in enumerate(names):
        own = {name: configs[name]}
        rows = slice(i * args.seeds, (i + 1) * args.seeds)
        programs[name] = compiled(paper.grid_trainer(own, seeds), keys[rows], jax.tree.map(lambda x: x[rows], hp))
    times = {name: [] for name in programs}
    for _ in range(args.rounds):
        for name, (state, chunk) in programs.items():
            t0 = time.perf_counter()
            state = jax.block_until_ready(chunk(state))
            times[name].append(time.perf_counter() - t0)
            programs[name] = (state, chunk)
    median = {name: statistics.median(t) for name, t in times.items()}
    singles = sum(median[n] for n in names)
    cfg = next(iter(configs.values()))[0]
    lines = report.header("grid_cost", f"{len(names)} variants x {args.seeds} seeds, preset=paper with "
                          f"{' '.join(overrides)}: {cfg.train.num_envs} envs per run, U = "
                          f"{cfg.train.updates_per_iteration}, {cfg.train.iterations_per_chunk} iterations a chunk; "
                          f"median of {args.rounds} interleaved rounds")
    lines += ["| program | runs | ms per chunk |", "|---|---|---|"]
    lines += [f"| {name} | {len(keys) if name == 'grid' else args.seeds} | {median[name] * 1e3:,.1f} |"
              for name in programs]
    lines += ["", f"**grid / sum of the {len(names)} single-variant programs: {median['grid'] / singles:.3f}** "
              f"({median['grid'] * 1e3:,.1f} ms against {singles * 1e3:,.1f} ms)."]
    print("\n".join(lines), flush=True)
    report.write(args.out, lines)
    return median["grid"] / singles


if __name__ == "__main__":
    main()

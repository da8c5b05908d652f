"""Parameter-noise resampling: drawing only the starting envs' perturbations vs drawing all of them.

For an actor of ant's shape (27 observations, 8 actions, 256x256 with LayerNorm), times one
resampling step inside a lax.scan (as in training, where the perturbations are loop-carried and
updated in place), with `starts` envs beginning an episode each step, in one run or in --seeds
runs under vmap (as experiments/sweep.py and vmapped seeds run it):
  before  noise.resample_all_if_any, what training did until commit 910cab0: when any episode
          starts, num_envs fresh perturbations, kept where an episode starts
  now     noise.resample_where (what training uses): draws num_envs // 256 or num_envs // 16
          perturbations when that many hold the starting envs, all of them when more start, none
          when no episode starts

    python experiments/bench_noise.py --num-envs 1024 4096 --seeds 1 4 --out experiments/results/noise.md
"""
from __future__ import annotations

from pddpg_jax import guard  # first: a bad environment (MUJOCO_GL) is one line, not a traceback

import argparse
import functools
import time

import jax
import jax.numpy as jnp

import report
from pddpg_jax import noise
from pddpg_jax.networks import Actor

METHODS = {"before": noise.resample_all_if_any, "now": noise.resample_where}


def step_program(method, params, steps, seeds):
    resample = METHODS[method] if seeds == 1 else jax.vmap(METHODS[method], in_axes=(0, 0, None, 0))

    @functools.partial(jax.jit, donate_argnums=0)  # donated like training's loop carry: updated in place
    def run(perturbation, done, key):  # done is an argument: as a constant XLA could fold the draws away
        def step(p, k):
            return resample(k if seeds == 1 else jax.random.split(k, seeds), p, params, done), None
        return jax.lax.scan(step, perturbation, jax.random.split(key, steps))[0]
    return run


def starting(num_envs, starts, seeds):
    done = jnp.zeros(num_envs).at[jnp.arange(starts) * (num_envs // max(starts, 1))].set(1.0)
    return done if seeds == 1 else jnp.tile(done, (seeds, 1))


def seconds_per_step(run, perturbation, done, steps, repeats):
    """(median seconds per step, the perturbations after the first, compiling call with key 0)."""
    first = jax.block_until_ready(run(jax.tree.map(jnp.copy, perturbation), done, jax.random.PRNGKey(0)))
    perturbation = jax.tree.map(jnp.copy, first)
    times = []
    for i in range(repeats):
        t0 = time.perf_counter()
        perturbation = jax.block_until_ready(run(perturbation, done, jax.random.PRNGKey(i + 1)))
        times.append(time.perf_counter() - t0)
    return sorted(times)[len(times) // 2] / steps, first


def check_same(results: dict, label: str):
    """Both methods must draw the very same perturbations: a faster wrong one proves nothing."""
    (a_name, a), (b_name, b) = results.items()
    if not all(bool(jnp.array_equal(x, y)) for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b))):
        raise AssertionError(f"{label}: {a_name} and {b_name} give different perturbations")


def main(argv=None):
    p = guard.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--num-envs", nargs="+", type=int, default=[1024, 4096, 16384, 32768])
    p.add_argument("--starts", nargs="+", type=int, default=[0, 3, 32, 512],
                   help="envs starting an episode per step (over num_envs // 16: all are drawn)")
    p.add_argument("--seeds", nargs="+", type=int, default=[1, 4], help="1: one run; more: vmapped runs")
    p.add_argument("--steps", type=int, default=10)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--out", default=None)
    args = p.parse_args(argv)

    actor = Actor(action_size=8, hidden=(256, 256), layer_norm=True)
    params = actor.init(jax.random.PRNGKey(0), jnp.zeros((1, 27)))
    size = sum(x.size for x in jax.tree.leaves(params))
    lines = [*report.header("bench_noise", f"actor of ant's shape, {size:,} parameters"),
             "| num_envs | seeds (vmapped) | envs starting per step | before: ms per step | now: ms per step | "
             "before / now |", "|---|---|---|---|---|---|"]
    print("\n".join(lines), flush=True)
    for seeds in args.seeds:
        programs = {m: step_program(m, params, args.steps, seeds) for m in METHODS}
        for n in args.num_envs:
            perturbation = noise.sample_perturbations(jax.random.PRNGKey(1), params, n)
            if seeds > 1:
                perturbation = jax.tree.map(lambda x: jnp.stack([x] * seeds), perturbation)
            for starts in [s for s in args.starts if s <= n]:
                done = starting(n, starts, seeds)
                timed = {m: seconds_per_step(programs[m], perturbation, done, args.steps, args.repeats) for m in METHODS}
                check_same({m: result for m, (_, result) in timed.items()}, f"{n} envs, {seeds} seeds, {starts} starting")
                t = {m: seconds for m, (seconds, _) in timed.items()}
                lines.append(f"| {n} | {seeds} | {starts} | {t['before'] * 1e3:.3f} | {t['now'] * 1e3:.3f} | "
                             f"{t['before'] / t['now']:.1f} |")
                print(lines[-1], flush=True)
            del perturbation
    report.write(args.out, lines)


if __name__ == "__main__":
    main()

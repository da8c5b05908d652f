"""What acting costs per env step, by exploration: the actor's forward pass for every env plus its noise.

For an actor of ant's shape (27 observations, 8 actions, 256x256 with LayerNorm), times one acting
step inside a lax.scan (as in training), side by side in one process:
  none          the clean actor
  gaussian      the clean actor plus N(0, sigma^2) action noise
  materialised  parameter noise as training did until this benchmark's commit: every env's
                perturbed actor theta + sigma eps_i is formed, then applied (vmap)
  exact         parameter noise now (noise.perturbed_actions): each Dense computes
                x W + b + sigma (x E_i + e_i), so no perturbed actor is formed
The two parameter-noise forms must give the same actions (to float32 rounding), or nothing is timed.

    python experiments/bench_acting.py --num-envs 1024 32768 --out experiments/results/acting.md
"""
from __future__ import annotations

from pddpg_jax import guard  # first: a bad environment (MUJOCO_GL) is one line, not a traceback

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np

import report
from pddpg_jax import noise
from pddpg_jax.networks import Actor

OBS, ACTIONS = 27, 8


def acting(actor, method: str):
    """act(params, eps, obs, key) -> actions for every env by `method`."""
    def act(params, eps, obs, key):
        if method == "none":
            return actor.apply(params, obs)
        if method == "gaussian":
            return noise.gaussian(key, actor.apply(params, obs), 0.2)
        if method == "materialised":
            return jax.vmap(actor.apply)(noise.perturb(params, eps, 0.2), obs)
        return noise.perturbed_actions(actor.apply, params, eps, 0.2, obs)
    return act


def step_program(act, steps):
    # params and eps are arguments, not constants folded into the program
    @jax.jit
    def run(params, eps, obs, key):  # the next step's observations depend on the actions: no step is skipped
        def step(obs, k):
            return obs + 0.01 * jnp.tile(act(params, eps, obs, k), (1, -(-OBS // ACTIONS)))[:, :OBS], None
        return jax.lax.scan(step, obs, jax.random.split(key, steps))[0]
    return run


def seconds_per_step(run, args, steps, repeats) -> float:
    jax.block_until_ready(run(*args, jax.random.PRNGKey(0)))
    times = []
    for i in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(run(*args, jax.random.PRNGKey(i + 1)))
        times.append(time.perf_counter() - t0)
    return sorted(times)[len(times) // 2] / steps


def main(argv=None):
    p = guard.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--num-envs", nargs="+", type=int, default=[1024, 32768])
    p.add_argument("--steps", type=int, default=20)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--out", default=None)
    args = p.parse_args(argv)

    actor = Actor(action_size=ACTIONS, hidden=(256, 256), layer_norm=True)
    params = actor.init(jax.random.PRNGKey(0), jnp.zeros((1, OBS)))
    size = sum(x.size for x in jax.tree.leaves(params))
    methods = ("none", "gaussian", "materialised", "exact")
    lines = [*report.header("bench_acting", f"actor of ant's shape, {size:,} parameters; ms per acting step"),
             "| num_envs | " + " | ".join(methods) + " | materialised / exact | exact / gaussian |",
             "|---|" + "---|" * (len(methods) + 2)]
    print("\n".join(lines), flush=True)
    for n in args.num_envs:
        eps = noise.sample_perturbations(jax.random.PRNGKey(1), params, n)
        obs = jax.random.normal(jax.random.PRNGKey(2), (n, OBS))
        # Compared in full float32: at JAX's default precision an H100 multiplies in TF32 (10-bit
        # mantissas), and the two forms round differently (1.8e-3 apart there); the timings use the default.
        with jax.default_matmul_precision("float32"):
            a, b = (np.asarray(jax.jit(acting(actor, m))(params, eps, obs, None)) for m in ("materialised", "exact"))
        if not np.allclose(a, b, rtol=1e-4, atol=1e-5):
            raise AssertionError(f"{n} envs: the two parameter-noise forms act differently "
                                 f"(max difference {np.abs(a - b).max():.2e})")
        t = {m: seconds_per_step(step_program(acting(actor, m), args.steps), (params, eps, obs), args.steps,
                                 args.repeats) * 1e3 for m in methods}
        lines.append(f"| {n} | " + " | ".join(f"{t[m]:.3f}" for m in methods)
                     + f" | {t['materialised'] / t['exact']:.2f} | {t['exact'] / t['gaussian']:.2f} |")
        print(lines[-1], flush=True)
        del eps
    report.write(args.out, lines)


if __name__ == "__main__":
    main()

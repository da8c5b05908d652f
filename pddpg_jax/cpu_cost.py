"""A floor on a run's time on a CPU, known before anything compiles: the arithmetic of its gradient updates
at the CPU's measured matrix-product rate. The env physics, the acting and the replay are left out, so a
run takes longer than this (ant's GPU defaults on a shared 2-core CPU: a floor of 28 hours, and days in all).

It exists so that a run started on a CPU with a GPU's defaults says so in its first lines, instead of
showing `compiling the first chunk... ETA ?` for minutes.
"""
from __future__ import annotations

import time

import jax
import jax.numpy as jnp

ONE_HOUR = 3600.0
CPU_RECIPE = "python -m pddpg_jax.run env=inverted_pendulum (minutes on a CPU; README: Set up)"


def kernel_weights(params) -> int:
    """Multiply-adds per sample of one forward pass: the sizes of the Dense kernels (2-D leaves)."""
    return sum(x.size for x in jax.tree.leaves(params) if x.ndim == 2)


def update_flops(batch_size: int, actor_weights: int, critic_weights: int) -> float:
    """FLOPs of one update (2 per multiply-add): the target actor and critic forward (1 + 1), the critic's
    forward and backward (3), the actor's forward and backward (3) through the critic's (3)."""
    return 2.0 * batch_size * (4 * actor_weights + 7 * critic_weights)


def num_updates(cfg) -> int:
    t = cfg.train
    iterations = cfg.num_iterations - min(t.learning_starts // t.num_envs, cfg.num_iterations)
    return iterations * t.updates_per_iteration


def matmul_rate(n: int = 512, repeats: int = 3) -> float:
    """FLOP/s of this device's float32 matrix product (the best of a few; a fraction of a second)."""
    x = jnp.ones((n, n), jnp.float32)
    product = jax.jit(lambda a: a @ a)
    product(x).block_until_ready()
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        product(x).block_until_ready()
        best = min(best, time.perf_counter() - t0)
    return 2.0 * n ** 3 / best


def floor_seconds(cfg, agent, rate: float) -> float | None:
    """At least this many seconds for the run's updates at `rate` FLOP/s (None for an agent kept packed)."""
    if not (hasattr(agent, "actor") and hasattr(agent, "critic")):
        return None
    flops = update_flops(cfg.train.batch_size, kernel_weights(agent.actor), kernel_weights(agent.critic))
    return num_updates(cfg) * flops / rate


def cost_note(cfg, seconds: float, rate: float) -> str:
    """The one line a CPU run whose floor exceeds an hour prints before it compiles."""
    from pddpg_jax.progress import hms

    t = cfg.train
    return (f"on this CPU the run takes more than {hms(seconds)}: its {num_updates(cfg):,} updates of batch "
            f"{t.batch_size:,} alone need that at the {rate / 1e9:,.0f} GFLOP/s measured here (physics not counted); "
            f"these are a GPU's settings. On a CPU try {CPU_RECIPE}")

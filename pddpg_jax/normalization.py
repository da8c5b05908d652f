"""Running mean and variance of observations (Chan et al.'s parallel update), as a pytree."""
from __future__ import annotations

import jax.numpy as jnp
from flax import struct


@struct.dataclass
class RunningStats:
    mean: jnp.ndarray
    m2: jnp.ndarray     # sum of squared deviations from the mean
    count: jnp.ndarray


def init(size: int) -> RunningStats:
    return RunningStats(jnp.zeros(size), jnp.zeros(size), jnp.zeros(()))


def update(stats: RunningStats, batch: jnp.ndarray) -> RunningStats:
    """Merges a batch of shape (n, size) into the running statistics."""
    n = batch.shape[0]
    batch_mean = batch.mean(0)
    batch_m2 = jnp.square(batch - batch_mean).sum(0)
    count = stats.count + n
    delta = batch_mean - stats.mean
    mean = stats.mean + delta * n / count
    m2 = stats.m2 + batch_m2 + jnp.square(delta) * stats.count * n / count
    return RunningStats(mean, m2, count)


def normalize(stats: RunningStats, x: jnp.ndarray, clip: float, enabled: bool = True,
              var_floor: float = 0.0) -> jnp.ndarray:
    """(x - mean) / std, clipped to +-clip. std = sqrt(var + 1e-8), or with var_floor > 0
    sqrt(max(var, var_floor)) as baselines' RunningMeanStd (1e-2): a feature that barely varies
    is then not blown up to +-clip."""
    if not enabled:
        return x
    var = stats.m2 / jnp.maximum(stats.count, 1.0)
    std = jnp.sqrt(jnp.maximum(var, var_floor)) if var_floor > 0 else jnp.sqrt(var + 1e-8)
    # Before any data the stats are (0, ~0): leave inputs unscaled rather than dividing by 1e-4.
    std = jnp.where(stats.count > 1, std, 1.0)
    return jnp.clip((x - stats.mean) / std, -clip, clip)

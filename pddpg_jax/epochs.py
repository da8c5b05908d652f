"""The paper's two curves, kept on device: per epoch of `epoch_steps` env steps, the epoch return
is the mean return of the training episodes that ended in it; "overall reward" is the running
average of all epoch returns so far and "reward history" the average of the last 100.
Epochs in which no episode ended are not counted. When one vectorised step is at least an epoch
(num_envs >= epoch_steps), every iteration closes one epoch.
"""
from __future__ import annotations

import jax.numpy as jnp
from flax import struct

HISTORY = 100


@struct.dataclass
class EpochStats:
    return_sum: jnp.ndarray      # returns of episodes that ended in the open epoch
    episode_count: jnp.ndarray
    steps: jnp.ndarray           # env steps in the open epoch
    num_epochs: jnp.ndarray      # closed epochs that had episodes
    epoch_return_sum: jnp.ndarray
    history: jnp.ndarray         # ring of the last HISTORY epoch returns
    last_return: jnp.ndarray


def init() -> EpochStats:
    zero = jnp.zeros(())
    return EpochStats(zero, zero, jnp.zeros((), jnp.int32), jnp.zeros((), jnp.int32), zero,
                      jnp.zeros(HISTORY), jnp.full((), jnp.nan))


def update(stats: EpochStats, return_sum, episode_count, steps, epoch_steps: int) -> EpochStats:
    s = stats.replace(return_sum=stats.return_sum + return_sum,
                      episode_count=stats.episode_count + episode_count, steps=stats.steps + steps)
    closes = s.steps >= epoch_steps
    counted = closes & (s.episode_count > 0)
    epoch_return = s.return_sum / jnp.maximum(s.episode_count, 1)
    history = s.history.at[s.num_epochs % HISTORY].set(
        jnp.where(counted, epoch_return, s.history[s.num_epochs % HISTORY]))
    return EpochStats(
        return_sum=jnp.where(closes, 0.0, s.return_sum),
        episode_count=jnp.where(closes, 0.0, s.episode_count),
        steps=jnp.where(closes, s.steps % epoch_steps, s.steps),
        num_epochs=s.num_epochs + counted,
        epoch_return_sum=s.epoch_return_sum + jnp.where(counted, epoch_return, 0.0),
        history=history,
        last_return=jnp.where(counted, epoch_return, s.last_return))


def overall_reward(stats: EpochStats):
    return jnp.where(stats.num_epochs > 0, stats.epoch_return_sum / jnp.maximum(stats.num_epochs, 1), jnp.nan)


def reward_history(stats: EpochStats):
    n = jnp.minimum(stats.num_epochs, HISTORY)
    return jnp.where(n > 0, stats.history.sum() / jnp.maximum(n, 1), jnp.nan)

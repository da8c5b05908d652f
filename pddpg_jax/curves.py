"""The paper's two curves, as its code base computes them, kept on device.

The paper's figures are the logs of OpenAI baselines' DDPG (`baselines/ddpg/training.py`):
  * "overall reward" is `rollout/return`: the mean return of *all* training episodes finished so
    far (`epoch_episode_rewards` is created before the epoch loop and never cleared);
  * "reward history" is `rollout/return_history`: the mean return of the last 100 finished
    episodes (`deque(maxlen=100)`).
Baselines logs both once per epoch (2,000 env steps in the paper); here they are read after every
chunk, and `env_steps / train.epoch_steps` is the epoch, the x axis of the paper's figures. (The
paper's text describes per-epoch averages instead; its figures, and these curves, are the above.)
With thousands of envs several episodes can end in one step: they enter the 100-episode window in
env order, as baselines' loop over a vectorised env's `done` appends them.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

HISTORY = 100  # episodes in reward history's window


@struct.dataclass
class EpisodeStats:
    return_sum: jax.Array   # sum of the returns of all finished episodes
    episodes: jax.Array     # int32: how many have finished
    window: jax.Array       # (HISTORY,) ring of the last HISTORY returns
    next_slot: jax.Array    # int32: where the next return goes in the ring


def init() -> EpisodeStats:
    return EpisodeStats(jnp.zeros(()), jnp.zeros((), jnp.int32), jnp.zeros(HISTORY), jnp.zeros((), jnp.int32))


def update(stats: EpisodeStats, returns: jax.Array, done: jax.Array) -> EpisodeStats:
    """Records the episodes that ended in this step: `returns[i]` is env i's episode return where
    `done[i] > 0` (other entries are ignored)."""
    ended = done > 0
    count = jnp.sum(ended, dtype=jnp.int32)
    rank = jnp.cumsum(ended, dtype=jnp.int32) - 1          # order among the envs that ended, by env index
    kept = ended & (rank >= count - HISTORY)                # more than HISTORY at once: the last ones stay
    slots = jnp.where(kept, (stats.next_slot + rank) % HISTORY, HISTORY)  # HISTORY: out of range, dropped
    return EpisodeStats(
        return_sum=stats.return_sum + jnp.sum(jnp.where(ended, returns, 0.0)),
        episodes=stats.episodes + count,
        window=stats.window.at[slots].set(returns.astype(stats.window.dtype), mode="drop"),
        next_slot=(stats.next_slot + count) % HISTORY)


def overall_reward(stats: EpisodeStats) -> jax.Array:
    """Mean return of all finished episodes (NaN before the first)."""
    return jnp.where(stats.episodes > 0, stats.return_sum / jnp.maximum(stats.episodes, 1), jnp.nan)


def reward_history(stats: EpisodeStats) -> jax.Array:
    """Mean return of the last HISTORY finished episodes (NaN before the first)."""
    n = jnp.minimum(stats.episodes, HISTORY)
    return jnp.where(n > 0, jnp.sum(stats.window) / jnp.maximum(n, 1), jnp.nan)

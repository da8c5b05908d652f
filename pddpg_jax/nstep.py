"""n-step returns for vectorised envs, with fixed shapes: every env keeps its last n transitions,
and once n are in, each step emits one n-step transition per env, that of the oldest step:

    reward   = r_0 + gamma r_1 + ... + gamma^(m-1) r_(m-1)
    next_obs = the observation after step m - 1,  terminated = whether step m - 1 terminated
    discount = gamma^m                            (the TD target: reward + discount (1 - terminated) Q')

where m = n, or fewer steps when the oldest step's episode ends inside the window (it is cut at its
first done, so no return mixes two episodes). The last n - 1 steps of a run are never emitted.
"""
from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from flax import struct


@struct.dataclass
class Window:
    steps: Any           # dict of (n, num_envs, ...) arrays, oldest first: obs, action, reward, next_obs, terminated, done
    pushed: jax.Array    # steps pushed so far (int32, saturating at n)


def init(example_step: dict, n: int, num_envs: int) -> Window:
    """example_step: one env's step (obs, action, reward, next_obs, terminated, done), unbatched."""
    steps = jax.tree.map(lambda x: jnp.zeros((n, num_envs) + jnp.shape(x), jnp.asarray(x).dtype), example_step)
    return Window(steps, jnp.zeros((), jnp.int32))


def push(window: Window, step: dict) -> Window:
    """Drops the oldest step, appends `step` (each leaf (num_envs, ...))."""
    n = jax.tree.leaves(window.steps)[0].shape[0]
    steps = jax.tree.map(lambda w, x: jnp.concatenate([w[1:], x[None]], axis=0), window.steps, step)
    return Window(steps, jnp.minimum(window.pushed + 1, n))


def full(window: Window) -> jax.Array:
    return window.pushed >= jax.tree.leaves(window.steps)[0].shape[0]


def emit(window: Window, gamma) -> dict:
    """The n-step transition of every env's oldest step: obs, action, reward, next_obs, terminated, discount."""
    s = window.steps
    n = s["reward"].shape[0]
    done = s["done"] > 0
    # m - 1: the index of the first done (the oldest step's episode ends there), else n - 1
    last = jnp.where(done.any(0), jnp.argmax(done, axis=0), n - 1)
    k = jnp.arange(n)[:, None]
    powers = gamma ** k.astype(jnp.float32)
    reward = jnp.sum(jnp.where(k <= last, powers * s["reward"], 0.0), axis=0)
    at_last = lambda x: jnp.take_along_axis(x, last.reshape((1, -1) + (1,) * (x.ndim - 2)), axis=0)[0]
    return {"obs": s["obs"][0], "action": s["action"][0], "reward": reward, "next_obs": at_last(s["next_obs"]),
            "terminated": at_last(s["terminated"]), "discount": gamma ** (last + 1).astype(jnp.float32)}

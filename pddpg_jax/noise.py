"""Exploration: Gaussian and Ornstein-Uhlenbeck action noise, and adaptive parameter-space noise.

Parameter noise (Plappert et al., 2018) keeps, per env, a perturbation direction eps of the actor's
shape; that env acts with mu_{theta + sigma * eps}(s). eps is resampled when that env's episode
starts; sigma adapts so that the perturbed policy stays about `delta` away from the clean one in
action space. Storing eps (not theta + sigma*eps) lets each env follow the current actor and the
current sigma. Memory: 4 bytes x actor parameters x num_envs (ant, 256x256 actor with LayerNorm:
about 76k parameters, 0.3 MB per env, 1.2 GB for 4096 envs).
"""
from __future__ import annotations

from typing import Any, Callable

import jax
import jax.numpy as jnp
from flax import struct


@struct.dataclass
class NoiseState:
    ou: jax.Array | None             # (num_envs, action_size) OU process values, for kind "ou"
    perturbation: Any | None         # actor-shaped pytree with a leading num_envs axis, for "adaptive"
    param_sigma: jax.Array           # current parameter-noise std (adaptive)
    param_distance: jax.Array        # last measured action-space distance (adaptive)


def gaussian(key, action, sigma):
    """Uncorrelated N(0, sigma^2) noise, independent per env and dimension, clipped to the box."""
    return jnp.clip(action + sigma * jax.random.normal(key, action.shape), -1.0, 1.0)


def ou_step(key, x, theta, mu, sigma, dt):
    """One Euler-Maruyama step of dx = theta (mu - x) dt + sigma sqrt(dt) dW."""
    return x + theta * (mu - x) * dt + sigma * jnp.sqrt(dt) * jax.random.normal(key, x.shape)


def ou_reset_where(x, done, mu):
    """Restarts the process of every env whose episode just ended."""
    return jnp.where(done[:, None] > 0, mu, x)


def _is_perturbed(path) -> bool:
    """LayerNorm scale and bias are left alone: only Dense kernels and biases get noise."""
    return not any("LayerNorm" in str(getattr(k, "key", k)) for k in path)


def sample_perturbation(key, params):
    """eps ~ N(0, I) in the actor's shape, zero on LayerNorm parameters."""
    leaves, treedef = jax.tree_util.tree_flatten_with_path(params)
    keys = jax.random.split(key, len(leaves))
    eps = [jax.random.normal(k, x.shape, x.dtype) if _is_perturbed(p) else jnp.zeros_like(x)
           for k, (p, x) in zip(keys, leaves)]
    return jax.tree_util.tree_unflatten(treedef, eps)


def sample_perturbations(key, params, num_envs):
    """One independent perturbation per env (leading axis num_envs)."""
    return jax.vmap(sample_perturbation, in_axes=(0, None))(jax.random.split(key, num_envs), params)


def perturb(params, eps, sigma):
    return jax.tree.map(lambda p, e: p + sigma * e, params, eps)


def resample_where(key, perturbation, params, done):
    """Fresh perturbations for the envs whose episode starts now; skipped when none does."""
    def resample(perturbation):
        fresh = sample_perturbations(key, params, done.shape[0])
        mask = lambda x: (done > 0).reshape(done.shape + (1,) * (x.ndim - 1))
        return jax.tree.map(lambda new, old: jnp.where(mask(new), new, old), fresh, perturbation)
    return jax.lax.cond(jnp.any(done > 0), resample, lambda p: p, perturbation)


def action_distance(apply_fn: Callable, params, eps, sigma, obs):
    """sqrt(mean((mu_theta(s) - mu_{theta + sigma eps}(s))^2)) over a batch of states."""
    clean = apply_fn(params, obs)
    noisy = apply_fn(perturb(params, eps, sigma), obs)
    return jnp.sqrt(jnp.mean(jnp.square(clean - noisy)))


def adapt_sigma(sigma, distance, delta, factor):
    """Grow sigma while the perturbed policy is closer than delta, shrink it when further."""
    return jnp.where(distance < delta, sigma * factor, sigma / factor)

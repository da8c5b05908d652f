"""Flax actor and critic, and the policy as an env sees it.

Both networks act in the unit action box [-1, 1]; `Policy` adds what surrounds the actor on
every path that acts (training, evaluation, rendering): observation normalisation before it and
the map onto the env's control range after it.
"""
from __future__ import annotations

from typing import Callable, NamedTuple, Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np

from pddpg_jax import normalization

ACTIVATIONS: dict[str, Callable] = {
    "relu": nn.relu, "tanh": nn.tanh, "elu": nn.elu, "gelu": nn.gelu, "swish": nn.swish}


class MLP(nn.Module):
    """Dense layers, each optionally followed by LayerNorm (before the activation, as Plappert et al.)."""
    hidden: Sequence[int]
    activation: str = "relu"
    layer_norm: bool = False

    @nn.compact
    def __call__(self, x):
        for size in self.hidden:
            x = nn.Dense(size)(x)
            if self.layer_norm:
                x = nn.LayerNorm()(x)
            x = ACTIVATIONS[self.activation](x)
        return x


class Actor(nn.Module):
    """Deterministic policy mu(s) in [-1, 1]^action_size."""
    action_size: int
    hidden: Sequence[int] = (256, 256)
    activation: str = "relu"
    layer_norm: bool = False

    @nn.compact
    def __call__(self, obs):
        x = MLP(self.hidden, self.activation, self.layer_norm)(obs)
        # A small last layer keeps initial actions near 0, away from tanh saturation (DDPG paper).
        x = nn.Dense(self.action_size, kernel_init=_centred(3e-3), bias_init=_centred(3e-3))(x)
        return jnp.tanh(x)


class Critic(nn.Module):
    """Q(s, a) for a unit-box action; returns shape (...,)."""
    hidden: Sequence[int] = (256, 256)
    activation: str = "relu"
    layer_norm: bool = False

    @nn.compact
    def __call__(self, obs, action):
        x = MLP(self.hidden, self.activation, self.layer_norm)(jnp.concatenate([obs, action], axis=-1))
        return nn.Dense(1, kernel_init=_centred(3e-3), bias_init=_centred(3e-3))(x)[..., 0]


def _centred(scale):
    """Uniform(-scale, scale) initialiser (flax's uniform is on [0, scale))."""
    base = nn.initializers.uniform(2 * scale)
    return lambda key, shape, dtype=jnp.float32: base(key, shape, dtype) - scale


class Networks(NamedTuple):
    actor: Actor
    critic: Critic


def make_networks(cfg, action_size: int) -> Networks:
    """The actor and critic a Config describes (`cfg.agent`, and `cfg.layer_norm`)."""
    a = cfg.agent
    return Networks(actor=Actor(action_size, a.actor_hidden, a.activation, cfg.layer_norm),
                    critic=Critic(a.critic_hidden, a.activation, cfg.layer_norm))


class Policy(NamedTuple):
    """mu(s) as the env sees it: raw observation -> normalised -> actor -> the env's control range."""
    actor: Actor
    obs_clip: float
    normalize_observations: bool
    low: np.ndarray            # the env's control range, per action dimension
    high: np.ndarray

    def normalize(self, stats: normalization.RunningStats, obs: jax.Array) -> jax.Array:
        """The actor's (and critic's) input for raw observations."""
        return normalization.normalize(stats, obs, self.obs_clip, self.normalize_observations)

    def to_env(self, unit_action: jax.Array) -> jax.Array:
        """Maps an action in [-1, 1] (what the actor outputs) onto the env's control range."""
        return self.low + (unit_action + 1.0) * 0.5 * (self.high - self.low)

    def __call__(self, params, stats: normalization.RunningStats, obs: jax.Array) -> jax.Array:
        """The clean deterministic action, in the env's units."""
        return self.to_env(self.actor.apply(params, self.normalize(stats, obs)))


def make_policy(cfg, actor: Actor, action_bounds: tuple[np.ndarray, np.ndarray]) -> Policy:
    low, high = action_bounds
    return Policy(actor, cfg.agent.obs_clip, cfg.agent.normalize_observations, low, high)

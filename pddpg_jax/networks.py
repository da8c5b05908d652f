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
    """Q(s, a) for a unit-box action; returns shape (...,). The action joins the hidden layers at
    layer `action_layer` (0: with the observation at the input; baselines' DDPG: 1, after the
    first hidden layer)."""
    hidden: Sequence[int] = (256, 256)
    activation: str = "relu"
    layer_norm: bool = False
    action_layer: int = 0

    @nn.compact
    def __call__(self, obs, action):
        k = self.action_layer
        x = obs if k else jnp.concatenate([obs, action], axis=-1)
        if k:
            x = jnp.concatenate([MLP(self.hidden[:k], self.activation, self.layer_norm)(x), action], axis=-1)
        x = MLP(self.hidden[k:], self.activation, self.layer_norm)(x)
        return nn.Dense(1, kernel_init=_centred(3e-3), bias_init=_centred(3e-3))(x)[..., 0]


class TwinCritic(Critic):
    """Two independent critics of one architecture (TD3's clipped double Q); returns shape (..., 2).
    Their parameters are one Critic's, stacked on a leading axis of 2."""

    @nn.compact
    def __call__(self, obs, action):
        both = nn.vmap(Critic, variable_axes={"params": 0}, split_rngs={"params": True}, in_axes=None,
                       out_axes=-1, axis_size=2)
        return both(self.hidden, self.activation, self.layer_norm, self.action_layer)(obs, action)


def _centred(scale):
    """Uniform(-scale, scale) initialiser (flax's uniform is on [0, scale))."""
    base = nn.initializers.uniform(2 * scale)
    return lambda key, shape, dtype=jnp.float32: base(key, shape, dtype) - scale


class Networks(NamedTuple):
    actor: Actor
    critic: Critic | TwinCritic


def make_networks(cfg, action_size: int) -> Networks:
    """The actor and critic `cfg.agent` describes: the same for every noise kind."""
    a = cfg.agent
    critic = TwinCritic if a.clipped_double_q else Critic
    return Networks(actor=Actor(action_size, a.actor_hidden, a.activation, a.layer_norm),
                    critic=critic(a.critic_hidden, a.activation, a.layer_norm, a.critic_action_layer))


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
        return to_env_action(unit_action, self.low, self.high)

    def __call__(self, params, stats: normalization.RunningStats, obs: jax.Array) -> jax.Array:
        """The clean deterministic action, in the env's units."""
        return self.to_env(self.actor.apply(params, self.normalize(stats, obs)))


def to_env_action(unit_action: jax.Array, low, high) -> jax.Array:
    """Maps an action in [-1, 1] (what the actor outputs) onto the control range [low, high]."""
    return low + (unit_action + 1.0) * 0.5 * (high - low)


def make_policy(cfg, actor: Actor, action_bounds: tuple[np.ndarray, np.ndarray]) -> Policy:
    low, high = action_bounds
    return Policy(actor, cfg.agent.obs_clip, cfg.agent.normalize_observations, low, high)

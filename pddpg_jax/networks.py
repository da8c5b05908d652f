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


def _centred(scale):
    """Uniform(-scale, scale) initialiser (flax's uniform is on [0, scale))."""
    base = nn.initializers.uniform(2 * scale)
    return lambda key, shape, dtype=jnp.float32: base(key, shape, dtype) - scale


# agent.initializers -> (hidden kernel, final kernel, final bias). "tf" is baselines' models.py under
# TF1: tf.layers.dense's default glorot-uniform kernels and zero biases, and the final layers'
# random_uniform_initializer(-3e-3, 3e-3) on the kernel only.
INITIALIZERS = {
    "flax": (nn.linear.default_kernel_init, _centred(3e-3), _centred(3e-3)),
    "tf": (nn.initializers.glorot_uniform(), _centred(3e-3), nn.initializers.zeros),
}


class MLP(nn.Module):
    """Dense layers, each optionally followed by LayerNorm (before the activation, as Plappert et al.)."""
    hidden: Sequence[int]
    activation: str = "relu"
    layer_norm: bool = False
    initializers: str = "flax"

    @nn.compact
    def __call__(self, x):
        for size in self.hidden:
            x = nn.Dense(size, kernel_init=INITIALIZERS[self.initializers][0])(x)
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
    initializers: str = "flax"

    @nn.compact
    def __call__(self, obs):
        x = MLP(self.hidden, self.activation, self.layer_norm, self.initializers)(obs)
        # A small last layer keeps initial actions near 0, away from tanh saturation (DDPG paper).
        _, kernel_init, bias_init = INITIALIZERS[self.initializers]
        x = nn.Dense(self.action_size, kernel_init=kernel_init, bias_init=bias_init)(x)
        return jnp.tanh(x)


class Critic(nn.Module):
    """Q(s, a) for a unit-box action; returns shape (...,). The action joins the hidden layers at
    layer `action_layer` (0: with the observation at the input; baselines' DDPG: 1, after the
    first hidden layer)."""
    hidden: Sequence[int] = (256, 256)
    activation: str = "relu"
    layer_norm: bool = False
    action_layer: int = 0
    initializers: str = "flax"

    @nn.compact
    def __call__(self, obs, action):
        k, init = self.action_layer, self.initializers
        x = obs if k else jnp.concatenate([obs, action], axis=-1)
        if k:
            x = jnp.concatenate([MLP(self.hidden[:k], self.activation, self.layer_norm, init)(x), action], axis=-1)
        x = MLP(self.hidden[k:], self.activation, self.layer_norm, init)(x)
        _, kernel_init, bias_init = INITIALIZERS[init]
        return nn.Dense(1, kernel_init=kernel_init, bias_init=bias_init)(x)[..., 0]


class TwinCritic(Critic):
    """Two independent critics of one architecture (TD3's clipped double Q); returns shape (..., 2).
    Their parameters are one Critic's, stacked on a leading axis of 2."""

    @nn.compact
    def __call__(self, obs, action):
        both = nn.vmap(Critic, variable_axes={"params": 0}, split_rngs={"params": True}, in_axes=None,
                       out_axes=-1, axis_size=2)
        return both(self.hidden, self.activation, self.layer_norm, self.action_layer, self.initializers)(obs, action)


class Networks(NamedTuple):
    actor: Actor
    critic: Critic | TwinCritic


def make_networks(cfg, action_size: int) -> Networks:
    """The actor and critic `cfg.agent` describes: the same for every noise kind."""
    a = cfg.agent
    critic = TwinCritic if a.clipped_double_q else Critic
    return Networks(actor=Actor(action_size, a.actor_hidden, a.activation, a.layer_norm, a.initializers),
                    critic=critic(a.critic_hidden, a.activation, a.layer_norm, a.critic_action_layer, a.initializers))


class Policy(NamedTuple):
    """mu(s) as the env sees it: raw observation -> normalised -> actor -> the env's control range."""
    actor: Actor
    obs_clip: float
    normalize_observations: bool
    low: np.ndarray            # the env's control range, per action dimension
    high: np.ndarray
    obs_var_floor: float = 0.0

    def normalize(self, stats: normalization.RunningStats, obs: jax.Array) -> jax.Array:
        """The actor's (and critic's) input for raw observations."""
        return normalization.normalize(stats, obs, self.obs_clip, self.normalize_observations, self.obs_var_floor)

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
    return Policy(actor, cfg.agent.obs_clip, cfg.agent.normalize_observations, low, high, cfg.agent.obs_var_floor)

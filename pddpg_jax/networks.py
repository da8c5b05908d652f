"""Flax actor and critic. Both act in the unit action box [-1, 1]; envs.to_env_action scales."""
from __future__ import annotations

from typing import Callable, Sequence

import flax.linen as nn
import jax.numpy as jnp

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

"""pddpg_jax: Prioritized DDPG with parameter-space noise, end to end on MJX.

    import pddpg_jax as pj
    cfg = pj.Config(env="ant", noise="adaptive")
    train = pj.make_train(cfg)                 # pure: train(key) -> (state, metrics)
    state, metrics = jax.jit(train)(jax.random.PRNGKey(0))

The trainer (and with it Brax and MuJoCo) is imported on first use, so `pddpg_jax.replay`,
`pddpg_jax.noise`, `pddpg_jax.variants` and the config need only JAX and Flax.
"""
import importlib

from pddpg_jax import noise, replay, variants
from pddpg_jax.config import (AgentConfig, Config, ConfigError, EnvConfig, Hyperparams, NoiseConfig,
                              ReplayConfig, TrainConfig, hyperparams)

_FROM_TRAIN = ("make_train", "make_trainer", "Trainer", "TrainState")

__all__ = ["Config", "ConfigError", "EnvConfig", "NoiseConfig", "ReplayConfig", "AgentConfig", "TrainConfig",
           "Hyperparams", "hyperparams", *_FROM_TRAIN, "noise", "replay", "variants"]


def __getattr__(name):
    if name in _FROM_TRAIN:
        return getattr(importlib.import_module("pddpg_jax.train"), name)
    raise AttributeError(f"module 'pddpg_jax' has no attribute {name!r}")

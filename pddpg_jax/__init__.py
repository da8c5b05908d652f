"""pddpg_jax: Prioritized DDPG with parameter-space noise, end to end on MJX.

    import pddpg_jax as pj
    cfg = pj.Config(env="ant", noise="adaptive")
    train = pj.make_train(cfg)                 # pure: train(key) -> (state, metrics)
    state, metrics = jax.jit(train)(jax.random.PRNGKey(0))
"""
from pddpg_jax import noise, replay
from pddpg_jax.config import (AgentConfig, Config, ConfigError, EnvConfig, Hyperparams, NoiseConfig,
                              ReplayConfig, TrainConfig, hyperparams)
from pddpg_jax.train import Trainer, TrainState, make_train, make_trainer

__all__ = ["Config", "ConfigError", "EnvConfig", "NoiseConfig", "ReplayConfig", "AgentConfig", "TrainConfig",
           "Hyperparams", "hyperparams", "make_train", "make_trainer", "Trainer", "TrainState", "noise", "replay"]

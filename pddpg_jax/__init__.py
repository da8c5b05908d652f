"""pddpg_jax: Prioritized DDPG with parameter-space noise, end to end on MJX.

    import pddpg_jax as pj
    cfg = pj.Config(env="ant", noise="adaptive")
    train = pj.make_train(cfg)                 # pure: train(key) -> (state, metrics)
    state, metrics = jax.jit(train)(jax.random.PRNGKey(0))

Every name is imported on first use: the trainer (and with it Brax and MuJoCo) when it is first used, so
`pddpg_jax.replay`, `pddpg_jax.noise`, `pddpg_jax.variants` and the config need only JAX and Flax; and
`import pddpg_jax` itself imports nothing, so that an entry point (`python -m pddpg_jax.run`) runs its first
lines (its stop handler: stopping.py) before the seconds of importing JAX.
"""
import importlib

_FROM_CONFIG = ("AgentConfig", "Config", "ConfigError", "EnvConfig", "Hyperparams", "NoiseConfig", "ReplayConfig",
                "TrainConfig", "hyperparams")
_FROM_TRAIN = ("make_train", "make_trainer", "Trainer", "TrainState")
_FROM_CLI_CONFIG = ("config_from_cli",)  # the command line's Config (Hydra groups and key=value overrides)
_MODULES = ("noise", "replay", "variants")

__all__ = [*_FROM_CONFIG, *_FROM_TRAIN, *_FROM_CLI_CONFIG, *_MODULES]


def __getattr__(name):
    if name in _MODULES:
        return importlib.import_module(f"pddpg_jax.{name}")
    for module, names in (("config", _FROM_CONFIG), ("train", _FROM_TRAIN), ("cli_config", _FROM_CLI_CONFIG)):
        if name in names:
            return getattr(importlib.import_module(f"pddpg_jax.{module}"), name)
    raise AttributeError(f"module 'pddpg_jax' has no attribute {name!r}")

"""What several test files share: a tiny training config on Brax's physics-free `fast` env."""
import jax
import numpy as np

from pddpg_jax.config import AgentConfig, Config, EnvConfig, NoiseConfig, ReplayConfig, TrainConfig


def small_config(noise="adaptive", prioritized=True, **train):
    t = dict(total_steps=640, num_envs=8, updates_per_iteration=2, batch_size=16, learning_starts=64,
             iterations_per_chunk=20, num_eval_envs=2, eval_every_chunks=2)
    t.update(train)
    return Config(env=EnvConfig(name="fast", episode_length=12), noise=NoiseConfig(kind=noise),
                  replay=ReplayConfig(capacity=512, prioritized=prioritized),
                  agent=AgentConfig(actor_hidden=(16,), critic_hidden=(16,)), train=TrainConfig(**t))


def leaves_close(a, b, **kw):
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        np.testing.assert_allclose(x, y, **kw)

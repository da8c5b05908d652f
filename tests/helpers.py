"""What several test files share: a tiny training config on Brax's physics-free `fast` env."""
import jax
import numpy as np

import pddpg_jax as pj


def small_config(noise="adaptive", prioritized=True, **train):
    t = dict(total_steps=640, num_envs=8, updates_per_iteration=2, batch_size=16, learning_starts=64,
             iterations_per_chunk=20, num_eval_envs=2, eval_every_chunks=2)
    t.update(train)
    return pj.Config(env=pj.EnvConfig(name="fast", episode_length=12), noise=pj.NoiseConfig(kind=noise),
                     replay=pj.ReplayConfig(capacity=512, prioritized=prioritized),
                     agent=pj.AgentConfig(actor_hidden=(16,), critic_hidden=(16,)),
                     train=pj.TrainConfig(**t))


def leaves_close(a, b, **kw):
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        np.testing.assert_allclose(x, y, **kw)

"""End to end: PDDPG learns to balance the MJX inverted pendulum on a CPU budget.

An untrained or random policy keeps the pole up for a handful of steps (eval return < 10 of a
possible 200); a broken critic, actor, target or replay cannot get near the threshold.
"""
import jax
import numpy as np

import pddpg_jax as pj

THRESHOLD = 120.0  # of 200 (episode_length); random actions score about 4


def test_pddpg_learns_inverted_pendulum():
    cfg = pj.Config(
        env=pj.EnvConfig(name="inverted_pendulum", episode_length=200),
        noise=pj.NoiseConfig(kind="gaussian", sigma=0.2),
        replay=pj.ReplayConfig(prioritized=True, capacity=100_000),
        agent=pj.AgentConfig(actor_hidden=(64, 64), critic_hidden=(64, 64)),
        train=pj.TrainConfig(total_steps=20_000, num_envs=8, updates_per_iteration=4, batch_size=128,
                             learning_starts=1000, iterations_per_chunk=250, num_eval_envs=8, eval_every_chunks=1))
    state, m = jax.jit(pj.make_train(cfg))(jax.random.PRNGKey(0))
    evals = np.asarray(m["eval_return"])
    first, last = evals[0], evals[-3:].mean()
    assert first < 100, f"the barely trained policy already balances ({first}): the test would prove nothing"
    assert last >= THRESHOLD, f"mean eval return of the last 3 evaluations {last:.1f} < {THRESHOLD}; all: {evals.round(1)}"
    assert np.isfinite(np.asarray(m["critic_loss"])).all()

"""End to end: PDDPG learns to balance the MJX inverted pendulum on a CPU budget.

Four seeds train in one vmapped program (on a CPU about as fast as one). An untrained policy
keeps the pole up for 2 steps of a possible 200 and random actions for about 4; a broken critic,
actor, target or replay cannot get near the thresholds. DDPG on this task oscillates (a seed can
reach 200 and fall back to 70), so the test asks for a typical seed, not every evaluation.
"""
import jax
import numpy as np

import pddpg_jax as pj


def test_pddpg_learns_inverted_pendulum():
    cfg = pj.Config(
        env=pj.EnvConfig(name="inverted_pendulum", episode_length=200),
        noise=pj.NoiseConfig(kind="gaussian", sigma=0.2),
        replay=pj.ReplayConfig(prioritized=True, capacity=100_000),
        agent=pj.AgentConfig(actor_hidden=(64, 64), critic_hidden=(64, 64), actor_lr=3e-4, critic_l2=1e-4),
        train=pj.TrainConfig(total_steps=20_000, num_envs=8, updates_per_iteration=4, batch_size=128,
                             learning_starts=1000, iterations_per_chunk=250, num_eval_envs=8, eval_every_chunks=1))
    _, m = jax.jit(jax.vmap(pj.make_train(cfg)))(jax.random.split(jax.random.PRNGKey(0), 4))
    evals = np.asarray(m["eval_return"])  # (seeds, evaluations)
    assert evals[:, 0].max() < 50, f"the barely trained policy already balances: the test would prove nothing\n{evals}"
    final = evals[:, -3:].mean(axis=1)
    assert np.median(final) >= 100, f"median over seeds of the last 3 evaluations {np.median(final):.1f} < 100\n{evals.round(1)}"
    assert evals.max(axis=1).min() >= 120, f"a seed never reached 120 of 200\n{evals.round(1)}"
    assert np.isfinite(np.asarray(m["critic_loss"])).all()

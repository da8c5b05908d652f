"""End to end: PDDPG learns to balance the MJX inverted pendulum on a CPU budget.

Four seeds train in one vmapped program (`learning_config`: 20,000 env steps each over 8 envs,
U = 4, batch 128, 64-64 nets with LayerNorm, Gaussian action noise, prioritized replay, a fresh
random initial state every episode, gamma 0.99, tau 0.05; an evaluation of 8 episodes of at most
200 steps, reward 1 per step, every 2,000 env steps). Two statistics, each a median over the
four seeds:
  * returns: a seed's score is its mean eval return over the last half of the evaluations
    (env steps 12k-20k), which smooths DDPG's oscillations on this task (a seed can reach 200
    and fall back to 50); the median score must reach RETURN_THRESHOLD;
  * values: the mean TD target of the last chunk's updates (the `q` metric) must reach
    VALUE_THRESHOLD: only a critic that bootstraps r + gamma Q' through many steps of survival
    gets there; with a one-step, sign-flipped or frozen target it stays near 1.

Measured with tests/learning_margins.py on this project's 2-core CPU, which reproduces CI's
floating point (each seed set is SEEDS seeds of the test's own program; base 0 is this test):
  median score, 6 seed sets (bases 0-5):  190, 183, 164, 126, 170, 154   (threshold 60);
    the lowest of the 24 seeds' scores was 99, and 20 of the 24 seeds reached 200
  median TD target, the same sets:         89, 99, 93, 111, 116, 98     (threshold 10);
    the lowest of the 24 seeds' was 67
  planted bugs (2-3 seed sets each), median score / median TD target:
    TD target r - gamma Q' (sign flipped)     69, 57, 68 / 0.44 each: fails on the values
    gamma ignored (target r)                  2.6, 2.0 / 1.00
    actor descends Q (loss sign)              2.0, 2.0
    target networks never updated             11.6, 2.3
    critic never updated                      2.3, 2.4 / 1.00
    random actions forever (learning_starts   14.6, 26.0 / 0 (no update); the untrained actor
      beyond the run)                           keeps the pole up for 11-41 steps
A flipped TD sign still teaches some balance (a sign-flipped target makes a game that avoids the
states just before a fall): its returns stay below good runs' but near the threshold, and its
values, bounded near 1/(1 + gamma), fail by a factor of 20.

Defaults that this config changes, and why: tau 0.05 (default 0.005) and gamma 0.99 (0.97). With
the defaults (the test's config before this one, on these CPUs), 2 seed sets gave median scores 40
and 52: most seeds settle within the budget on balancing the pole while the cart drifts into the
end of the rail (eval returns 33-40), so the old "every seed reaches 120" sat on a knife's edge.
With gamma 0.99 and tau 0.005 the medians were 41-80 (4 sets); tau 0.02-0.1 learned on every seed.
"""
from __future__ import annotations

import jax
import numpy as np

import pddpg_jax as pj

SEEDS = 4
RETURN_THRESHOLD = 60.0   # of 200: the median over seeds of the mean eval return over the last half
VALUE_THRESHOLD = 10.0    # the median over seeds of the last chunk's mean TD target


def learning_config(**train) -> pj.Config:
    t = dict(total_steps=20_000, num_envs=8, updates_per_iteration=4, batch_size=128, learning_starts=1000,
             iterations_per_chunk=250, num_eval_envs=8, eval_every_chunks=1)
    t.update(train)
    return pj.Config(
        env=pj.EnvConfig(name="inverted_pendulum", episode_length=200),
        noise=pj.NoiseConfig(kind="gaussian", sigma=0.2),
        replay=pj.ReplayConfig(prioritized=True, capacity=100_000),
        agent=pj.AgentConfig(actor_hidden=(64, 64), critic_hidden=(64, 64), actor_lr=3e-4, critic_l2=1e-4,
                             gamma=0.99, tau=0.05),
        train=pj.TrainConfig(**t))


def seed_scores(evals: np.ndarray) -> np.ndarray:
    """Each seed's mean eval return over the last half of its evaluations; evals: (seeds, evaluations)."""
    return evals[:, evals.shape[1] // 2:].mean(axis=1)


def train_seeds(cfg: pj.Config, keys) -> dict:
    """Metrics per seed and chunk of len(keys) runs vmapped in one program."""
    _, metrics = jax.jit(jax.vmap(pj.make_train(cfg)))(keys)
    return jax.tree.map(np.asarray, metrics)


def test_pddpg_learns_inverted_pendulum():
    m = train_seeds(learning_config(), jax.random.split(jax.random.PRNGKey(0), SEEDS))
    evals, values = m["eval_return"], m["q"][:, -1]
    assert np.isfinite(m["critic_loss"]).all()
    scores = seed_scores(evals)
    assert np.median(scores) >= RETURN_THRESHOLD, (
        f"median over seeds of the mean eval return over the last half of training {np.median(scores):.1f} "
        f"< {RETURN_THRESHOLD} (seed scores {scores.round(1)})\n{evals.round(1)}")
    assert np.median(values) >= VALUE_THRESHOLD, (
        f"median over seeds of the last chunk's mean TD target {np.median(values):.2f} < {VALUE_THRESHOLD} "
        f"(per seed {values.round(2)}): the critic has not learned multi-step values")

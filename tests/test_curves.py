"""The paper's two curves against a NumPy replica of OpenAI baselines' DDPG logging loop."""
from collections import deque

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from pddpg_jax import curves


def baselines_replica(rewards, dones, log_every):
    """What baselines/ddpg/training.py logs as rollout/return and rollout/return_history: the mean
    of all finished episodes' returns (epoch_episode_rewards is never cleared) and of the last 100
    (a deque), with a vectorised env's finished episodes appended in env order."""
    epoch_episode_rewards, episode_rewards_history = [], deque(maxlen=100)
    episode_reward = np.zeros(rewards.shape[1])
    logged = []
    for t in range(len(rewards)):
        episode_reward += rewards[t]
        for d in range(len(dones[t])):
            if dones[t, d]:
                epoch_episode_rewards.append(episode_reward[d])
                episode_rewards_history.append(episode_reward[d])
                episode_reward[d] = 0.0
        if (t + 1) % log_every == 0:
            logged.append([np.mean(epoch_episode_rewards) if epoch_episode_rewards else np.nan,
                           np.mean(episode_rewards_history) if episode_rewards_history else np.nan])
    return np.array(logged)


@jax.jit
def device_curves(rewards, dones):
    """The training loop's bookkeeping (train.act_and_store), read after every step."""
    def step(carry, x):
        stats, running = carry
        reward, done = x
        returns = running + reward
        stats = curves.update(stats, returns, done)
        return (stats, jnp.where(done > 0, 0.0, returns)), (curves.overall_reward(stats), curves.reward_history(stats))
    _, (overall, history) = jax.lax.scan(step, (curves.init(), jnp.zeros(rewards.shape[1])), (rewards, dones))
    return jnp.stack([overall, history], axis=1)


def episodes(kind, num_envs, steps, seed):
    rng = np.random.default_rng(seed)
    rewards = rng.normal(1.0, 2.0, size=(steps, num_envs)).astype(np.float32)
    if kind == "synchronous":  # every env ends every 25 steps, all in the same step
        dones = np.zeros((steps, num_envs), np.float32)
        dones[24::25] = 1.0
    else:  # staggered: each env ends with probability 0.04 per step
        dones = (rng.random((steps, num_envs)) < 0.04).astype(np.float32)
    return rewards, dones


@pytest.mark.parametrize("kind, num_envs", [("synchronous", 64), ("staggered", 64), ("synchronous", 256)])
def test_curves_match_baselines_logging(kind, num_envs):
    # 256 envs ending together: 256 episodes enter a 100-episode window in one step, in env order.
    rewards, dones = episodes(kind, num_envs, steps=400, seed=num_envs)
    log_every = 5
    want = baselines_replica(rewards.astype(np.float64), dones, log_every)
    got = np.asarray(device_curves(rewards, dones))[log_every - 1::log_every]
    np.testing.assert_allclose(got, want, rtol=2e-5, atol=1e-4)  # NaN where no episode has ended yet, too
    if kind == "synchronous":
        assert np.isnan(got[:4]).all() and not np.isnan(got[5:]).any()
    # The two curves really differ (the old per-epoch version made them equal with synchronous ends).
    assert np.nanmax(np.abs(want[:, 0] - want[:, 1])) > 0.1


def test_a_burst_of_more_than_100_episodes_keeps_the_last_100_in_env_order():
    returns = jnp.arange(150.0)
    stats = curves.update(curves.update(curves.init(), jnp.full(3, -1.0), jnp.ones(3)), returns, jnp.ones(150))
    assert int(stats.episodes) == 153
    np.testing.assert_allclose(curves.reward_history(stats), np.mean(np.arange(50, 150)))
    np.testing.assert_allclose(curves.overall_reward(stats), (np.arange(150).sum() - 3) / 153, rtol=1e-6)

"""Deterministic-policy evaluation on separate envs: one full episode per env, no exploration."""
from __future__ import annotations

import jax
import jax.numpy as jnp

from pddpg_jax import envs, normalization


def make_evaluate(env, actor, num_envs: int, episode_length: int, action_repeat: int,
                  obs_clip: float, normalize_observations: bool):
    """Returns evaluate(actor_params, normalizer, key) -> {"eval_return", "eval_return_std"}."""
    eval_env = envs.vectorize(env, num_envs, episode_length, action_repeat, auto_reset=False)
    low, high = envs.action_bounds(env)
    num_steps = -(-episode_length // action_repeat)

    def evaluate(actor_params, normalizer, key):
        def step(carry, _):
            state, returns, alive = carry
            obs = normalization.normalize(normalizer, state.obs, obs_clip, normalize_observations)
            action = envs.to_env_action(actor.apply(actor_params, obs), low, high)
            state = eval_env.step(state, action)
            returns = returns + alive * state.reward
            return (state, returns, alive * (1.0 - state.done)), None

        init = (eval_env.reset(key), jnp.zeros(num_envs), jnp.ones(num_envs))
        (_, returns, _), _ = jax.lax.scan(step, init, None, length=num_steps)
        return {"eval_return": returns.mean(), "eval_return_std": returns.std()}

    return evaluate


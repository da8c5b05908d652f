"""Deterministic-policy evaluation on separate envs: one full episode per env, no exploration, ended
when every env's episode has:
`make_evaluate(env, policy, ...)`. The command that evaluates a run's checkpoint,
`python -m pddpg_jax.evaluate RUN_DIR`, lives in pddpg_jax/commands/evaluate.py."""
from __future__ import annotations

import jax
import jax.numpy as jnp

from pddpg_jax import envs
from pddpg_jax.networks import Policy


def make_evaluate(env, policy: Policy, num_envs: int, episode_length: int, action_repeat: int):
    """Returns evaluate(actor_params, normalizer, key) -> {"eval_return", "eval_return_std", "eval_steps": the
    vectorised steps it took}."""
    eval_env = envs.vectorize(env, num_envs, episode_length, action_repeat, auto_reset=False)
    num_steps = -(-episode_length // action_repeat)

    def evaluate(actor_params, normalizer, key):
        def step(carry):
            state, returns, alive, t = carry
            state = eval_env.step(state, policy(actor_params, normalizer, state.obs))
            returns = returns + jnp.where(alive > 0, state.reward, 0.0)  # a NaN after the end must not count
            return state, returns, alive * (1.0 - state.done), t + 1

        # Until every episode has ended (terminated, or at the time limit): a task whose episodes end early
        # (hopper falling) stops there rather than stepping its envs to the limit. Under vmap (a grid's
        # runs) the loop runs until the last run's episodes end; the others' returns no longer change.
        running = lambda carry: (carry[3] < num_steps) & jnp.any(carry[2] > 0)
        init = (eval_env.reset(key), jnp.zeros(num_envs), jnp.ones(num_envs), jnp.zeros((), jnp.int32))
        _, returns, _, steps = jax.lax.while_loop(running, step, init)
        return {"eval_return": returns.mean(), "eval_return_std": returns.std(), "eval_steps": steps}

    return evaluate

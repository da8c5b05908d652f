"""Deterministic-policy evaluation on separate envs: one full episode per env, no exploration.

As a library: `make_evaluate(env, policy, ...)`. As a command:
`python -m pddpg_jax.evaluate RUN_DIR [--step N] [--seed S]` prints the eval return of a run's
latest (or chosen) checkpoint.
"""
from __future__ import annotations

if __name__ == "__main__":  # the command: its guard before this module's imports load MuJoCo
    import pddpg_jax.commands.guard  # noqa: F401

import argparse

import jax
import jax.numpy as jnp

from pddpg_jax import envs
from pddpg_jax.networks import Policy


def make_evaluate(env, policy: Policy, num_envs: int, episode_length: int, action_repeat: int):
    """Returns evaluate(actor_params, normalizer, key) -> {"eval_return", "eval_return_std"}."""
    eval_env = envs.vectorize(env, num_envs, episode_length, action_repeat, auto_reset=False)
    num_steps = -(-episode_length // action_repeat)

    def evaluate(actor_params, normalizer, key):
        def step(carry, _):
            state, returns, alive = carry
            state = eval_env.step(state, policy(actor_params, normalizer, state.obs))
            returns = returns + jnp.where(alive > 0, state.reward, 0.0)  # a NaN after the end must not count
            return (state, returns, alive * (1.0 - state.done)), None

        init = (eval_env.reset(key), jnp.zeros(num_envs), jnp.ones(num_envs))
        (_, returns, _), _ = jax.lax.scan(step, init, None, length=num_steps)
        return {"eval_return": returns.mean(), "eval_return_std": returns.std()}

    return evaluate


def main(argv=None) -> int:
    """python -m pddpg_jax.evaluate RUN_DIR [--step N] [--seed S]: eval return of a checkpoint."""
    from pddpg_jax.rundir import restore_or_exit

    p = argparse.ArgumentParser(prog="python -m pddpg_jax.evaluate", description=main.__doc__)
    p.add_argument("run_dir")
    p.add_argument("--step", type=int, default=None, help="checkpoint step (default: latest)")
    p.add_argument("--seed", type=int, default=0, help="seed of the evaluation episodes")
    args = p.parse_args(argv)
    cfg, trainer, state, step = restore_or_exit(args.run_dir, args.step)
    result = jax.device_get(jax.jit(trainer.evaluate)(state, jax.random.PRNGKey(args.seed)))
    print(f"{cfg.env.name} checkpoint {step:,}: eval return {float(result['eval_return']):.2f} "
          f"+- {float(result['eval_return_std']):.2f} over {cfg.train.num_eval_envs} episodes")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""A uniform-random policy's return on each of the paper's ten tasks, as this harness runs them
(`preset=paper`: its env settings and Gymnasium's episode lengths): the lower bound of the normalised
scores in experiments/results/paper/bounds.yaml.

    python experiments/random_returns.py [--tasks hopper ...] [--episodes 100] [--seed 0]

Each task: --episodes episodes at once (vmapped), actions drawn uniformly from the env's control
range at every step, each episode's return summed until it ends (termination or time limit), as
evaluate.py sums the deterministic actor's. Prints YAML: per task the mean return, its standard
deviation over episodes and the number of episodes.
"""
from __future__ import annotations

from pddpg_jax import guard  # first: a bad environment (MUJOCO_GL) is one line, not a traceback

import argparse
import sys

import jax
import jax.numpy as jnp
import numpy as np
import yaml

from pddpg_jax import envs
from pddpg_jax.cli_config import group_options, parse

TASKS = ("halfcheetah", "hopper", "walker2d", "ant", "reacher", "inverted_pendulum", "inverted_double_pendulum",
         "humanoidstandup", "humanoid", "swimmer")


def random_returns(task: str, episodes: int, seed: int) -> np.ndarray:
    """The returns of `episodes` uniform-random episodes of `task` under preset=paper."""
    e = parse([f"env={task}", "preset=paper"])[0].env
    base = envs.make_env(e.name, e.backend, e.solver_iterations, e.ls_iterations)
    low, high = envs.action_bounds(base)
    env = envs.vectorize(base, episodes, e.episode_length, e.action_repeat, auto_reset=False)

    def step(carry, key):
        state, returns, alive = carry
        action = jax.random.uniform(key, (episodes, len(low)), minval=low, maxval=high)
        state = env.step(state, action)
        returns = returns + jnp.where(alive > 0, state.reward, 0.0)
        return (state, returns, alive * (1.0 - state.done)), None

    @jax.jit
    def rollout(key):
        reset_key, action_key = jax.random.split(key)
        init = (env.reset(reset_key), jnp.zeros(episodes), jnp.ones(episodes))
        steps = -(-e.episode_length // e.action_repeat)
        (_, returns, _), _ = jax.lax.scan(step, init, jax.random.split(action_key, steps))
        return returns

    return np.asarray(rollout(jax.random.PRNGKey(seed)))


def main(argv=None) -> int:
    p = guard.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--tasks", nargs="+", default=list(TASKS))
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    for task in args.tasks:  # all of them before the first rollout (minutes): a typo is one line, exit 2
        if task not in group_options("env"):
            p.error(f"--tasks {task!r} is not an env; valid: {', '.join(TASKS)} (the paper's), or any other env= of "
                    "python -m pddpg_jax.run --help")
    for task in args.tasks:
        returns = random_returns(task, args.episodes, args.seed)
        print(yaml.safe_dump({task: {"random": round(float(returns.mean()), 2), "random_std": round(float(returns.std()), 2),
                                     "episodes": len(returns)}}, sort_keys=False), end="", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

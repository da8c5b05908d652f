"""Brax/MJX environments, vectorised, with auto-reset that keeps the true final observation.

Brax's own AutoResetWrapper overwrites the observation of a finished episode with the reset
observation, so a learner cannot bootstrap through a time limit. `AutoReset` below does the same
reset but first keeps the real last observation in `state.info["final_obs"]`, and the transition
builder separates `terminated` (no bootstrap) from time-limit `truncation` (bootstrap).
"""
from __future__ import annotations

import contextlib
import copy
import io
import warnings
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

# MJX prints "Failed to import warp" when its optional Warp backend is absent; it is not used here.
with warnings.catch_warnings(), contextlib.redirect_stdout(io.StringIO()):
    warnings.simplefilter("ignore")
    from brax import envs as brax_envs
    from brax.envs.base import Env, PipelineEnv, State, Wrapper
    from brax.envs.wrappers.training import EpisodeWrapper, VmapWrapper

ENV_NAMES = ("ant", "halfcheetah", "hopper", "humanoid", "humanoidstandup", "inverted_pendulum",
             "inverted_double_pendulum", "pusher", "reacher", "swimmer", "walker2d", "fast")


def make_env(name_or_env: Any, backend: str = "mjx", solver_iterations: int = 0, ls_iterations: int = 0) -> Env:
    """A single (unbatched) Brax env by name, or the user's own object with the Env interface.
    solver_iterations / ls_iterations > 0 replace the env's MJX constraint-solver settings."""
    if not isinstance(name_or_env, str):
        return with_solver(name_or_env, solver_iterations, ls_iterations)
    if name_or_env not in ENV_NAMES:
        raise ValueError(f"env={name_or_env!r} is not a known environment; valid: {', '.join(ENV_NAMES)}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # brax warns that its own pipelines are unmaintained
        if name_or_env == "fast":  # a toy env without physics, for tests
            env = brax_envs.get_environment("fast")
        elif name_or_env == "swimmer" and backend == "mjx":
            env = _mjx_swimmer()
        else:
            env = brax_envs.get_environment(name_or_env, backend=backend)
    return with_solver(env, solver_iterations, ls_iterations)


def _mjx_swimmer() -> Env:
    """Brax's Swimmer accepts only backend="generalized", but MJX simulates its model, fluid drag
    (opt.viscosity and opt.density) included: build it as Brax does, then give it the MJX pipeline."""
    env = brax_envs.get_environment("swimmer", backend="generalized")
    PipelineEnv.__init__(env, sys=env.sys, backend="mjx", n_frames=env._n_frames)
    return env


def with_solver(env: Env, iterations: int = 0, ls_iterations: int = 0) -> Env:
    """The env with `iterations` constraint-solver iterations and `ls_iterations` line-search steps
    (0 keeps the env's own). For MJX, Brax sets 1 and 4 for ant and humanoid but keeps the XML's
    values elsewhere (halfcheetah: 4 and 50, and its step costs ten times ant's). Fewer
    iterations change the physics, so this is an opt-in (experiments/results/env_step.md)."""
    changes = {k: v for k, v in (("opt.iterations", iterations), ("opt.ls_iterations", ls_iterations)) if v}
    if not changes:
        return env
    if not hasattr(getattr(env, "sys", None), "tree_replace"):
        raise ValueError(f"env.solver_iterations / env.ls_iterations need an env with a Brax system (env.sys); "
                         f"{type(env).__name__} has none")
    env = copy.copy(env)  # the caller's env keeps its settings
    env.sys = env.sys.tree_replace(changes)
    return env


def strong_types(tree):
    """Drops JAX weak types. Brax's wrappers make some leaves weakly typed in reset and not in
    step (or the reverse); a state fed back into a jitted function then no longer matches the
    compiled signature and the whole program is silently compiled again on the next call."""
    return jax.tree.map(lambda x: jax.lax.convert_element_type(x, x.dtype) if isinstance(x, jax.Array) else x, tree)


class AutoReset(Wrapper):
    """Resets finished envs to their first state, keeping the pre-reset obs in info['final_obs']."""

    def reset(self, rng: jax.Array) -> State:
        state = self.env.reset(rng)
        state.info["first_pipeline_state"] = state.pipeline_state
        state.info["first_obs"] = state.obs
        state.info["final_obs"] = state.obs
        return strong_types(state)

    def step(self, state: State, action: jax.Array) -> State:
        if "steps" in state.info:
            state.info["steps"] = jnp.where(state.done, 0, state.info["steps"])
        state = self.env.step(state.replace(done=jnp.zeros_like(state.done)), action)

        def where_done(first, current):
            done = state.done.reshape(state.done.shape + (1,) * (current.ndim - state.done.ndim))
            return jnp.where(done, first, current)

        state.info["final_obs"] = state.obs
        pipeline_state = jax.tree.map(where_done, state.info["first_pipeline_state"], state.pipeline_state)
        obs = where_done(state.info["first_obs"], state.obs)
        return strong_types(state.replace(pipeline_state=pipeline_state, obs=obs))


def vectorize(env: Env, num_envs: int, episode_length: int, action_repeat: int = 1,
              auto_reset: bool = True) -> Env:
    """Batched env: reset(key) gives num_envs states; step takes actions of shape (num_envs, A)."""
    env = EpisodeWrapper(env, episode_length, action_repeat)
    env = VmapWrapper(env, batch_size=num_envs)  # reset(key) splits the key into num_envs
    return AutoReset(env) if auto_reset else env


def observation_size(env: Env) -> int:
    """The env's observation width, from the shapes of an abstract reset. Brax's own
    `env.observation_size` runs a real reset op by op, which compiles hundreds of tiny programs
    (about 35 s for ant on a CPU) every time a trainer is built."""
    obs = jax.eval_shape(env.reset, jax.random.PRNGKey(0)).obs
    return int(obs.shape[-1])


def action_bounds(env: Env) -> tuple[np.ndarray, np.ndarray]:
    """Per-dimension (low, high) of the env's controls; [-1, 1] where the model sets no limit."""
    size = env.action_size
    low, high = -np.ones(size, np.float32), np.ones(size, np.float32)
    model = getattr(getattr(env, "sys", None), "mj_model", None)
    if model is not None and model.nu == size:
        limited = np.asarray(model.actuator_ctrllimited, bool)
        ranges = np.asarray(model.actuator_ctrlrange, np.float32)
        low = np.where(limited, ranges[:, 0], low).astype(np.float32)
        high = np.where(limited, ranges[:, 1], high).astype(np.float32)
    return low, high


def to_env_action(unit_action: jax.Array, low, high) -> jax.Array:
    """Maps an action in [-1, 1] (what the actor outputs) onto the env's control range."""
    return low + (unit_action + 1.0) * 0.5 * (high - low)


def step_outputs(state: State) -> dict[str, jax.Array]:
    """What the learner needs from a step: reward, the real next obs, termination vs truncation."""
    truncated = state.info["truncation"]
    done = state.done
    return {
        "reward": state.reward,
        "next_obs": state.info["final_obs"],
        "terminated": done * (1.0 - truncated),
        "done": done,
    }


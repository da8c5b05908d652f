"""gymnax's classic tasks as a Brax `Env`.

gymnax envs are functional (`reset_env(key, params)`, `step_env(key, state, action, params)`), and
their `step` adds an auto-reset and the time limit. This adapter steps with `step_env`, gymnax's raw
transition, whose `done` is the task's own termination only (gymnax keeps the time limit apart, in
`is_truncated`: state.time >= params.max_steps_in_episode). The time limit is then envs.vectorize's
EpisodeWrapper's, whose step counter is gymnax's time counter (both count the steps since the reset):
env.episode_length, which the env groups set to gymnax's max_steps_in_episode, truncates (bootstraps)
and AutoReset resets from a fresh draw of gymnax's reset. The state's info carries the key that
step_env's randomness (none for Pendulum or MountainCarContinuous) is drawn from.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

import gymnax
from brax.envs.base import Env, State

_STEP_STREAM = 0x57E9  # folded into the reset key: the key stream of step_env's randomness


class GymnaxEnv(Env):
    """A gymnax env (with its default params) with the Brax Env interface (pipeline_state: gymnax's state)."""

    def __init__(self, env_id: str):
        self.env_id = env_id
        self.env, self.params = gymnax.make(env_id)

    def reset(self, rng: jax.Array) -> State:
        obs, state = self.env.reset(rng, self.params)
        zero = jnp.zeros((), jnp.float32)
        return State(pipeline_state=state, obs=obs.astype(jnp.float32), reward=zero, done=zero, metrics={},
                     info={"step_key": jax.random.fold_in(rng, _STEP_STREAM)})

    def step(self, state: State, action: jax.Array) -> State:
        key, step_key = jax.random.split(state.info["step_key"])
        obs, env_state, reward, terminated, _ = self.env.step_env(step_key, state.pipeline_state, action, self.params)
        return state.replace(pipeline_state=env_state, obs=obs.astype(jnp.float32),
                             reward=jnp.asarray(reward, jnp.float32), done=jnp.asarray(terminated, jnp.float32),
                             info={**state.info, "step_key": key})

    @property
    def max_steps_in_episode(self) -> int:
        """gymnax's own time limit (its is_truncated)."""
        return int(self.params.max_steps_in_episode)

    @property
    def observation_size(self) -> int:
        return int(self.env.observation_space(self.params).shape[0])

    @property
    def action_size(self) -> int:
        return int(self.env.action_space(self.params).shape[0])

    @property
    def backend(self) -> str:
        return "gymnax"

    @property
    def control_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        space = self.env.action_space(self.params)
        shape = space.shape
        return (np.broadcast_to(np.asarray(space.low, np.float32), shape).copy(),
                np.broadcast_to(np.asarray(space.high, np.float32), shape).copy())

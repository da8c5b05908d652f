"""MuJoCo Playground's DM Control Suite as a Brax `Env`, on MJX's JAX implementation.

Playground's `MjxEnv` has its own State (`data` where Brax has `pipeline_state`); this adapter only
converts between the two, so Brax's EpisodeWrapper and envs.AutoReset run on it unchanged, as they do
in Playground's own training wrapper (wrapper.wrap_for_brax_training). The episode's time limit and
action repeat are therefore ours (env.episode_length, env.action_repeat: the env groups set
Playground's values); a DMC task never terminates (its `done` is set only by a NaN state).
impl="jax": Playground's default is Warp, which needs CUDA and the warp-lang package.
"""
from __future__ import annotations

import contextlib
import io
import warnings

import jax
import numpy as np

# Playground and MJX print "Failed to import warp" when the Warp backend is absent; it is not used here.
with warnings.catch_warnings(), contextlib.redirect_stdout(io.StringIO()):
    warnings.simplefilter("ignore")
    from brax.envs.base import Env, State
    from mujoco_playground._src import mjx_env
    from mujoco_playground import registry


def load(task: str):
    """Playground's own env of DMC task `task` (its name, e.g. "CheetahRun") on MJX's JAX implementation."""
    with warnings.catch_warnings(), contextlib.redirect_stdout(io.StringIO()):
        warnings.simplefilter("ignore")  # MuJoCo's deprecation notes on the suite's XML
        return registry.dm_control_suite.load(task, config_overrides={"impl": "jax"})


def default_config(task: str):
    """Playground's env config of the task (episode_length, action_repeat, ctrl_dt, sim_dt, ...)."""
    return registry.dm_control_suite.get_default_config(task)


class PlaygroundEnv(Env):
    """A Playground DMC env with the Brax Env interface (State.pipeline_state is Playground's data)."""

    def __init__(self, task: str):
        self.task = task
        self.env = load(task)

    def reset(self, rng: jax.Array) -> State:
        return _to_brax(self.env.reset(rng))

    def step(self, state: State, action: jax.Array) -> State:
        return _to_brax(self.env.step(_to_playground(state), action))

    @property
    def observation_size(self) -> int:
        return int(jax.eval_shape(self.env.reset, jax.random.PRNGKey(0)).obs.shape[-1])

    @property
    def action_size(self) -> int:
        return self.env.action_size

    @property
    def backend(self) -> str:
        return "mjx"

    @property
    def mj_model(self):
        return self.env.mj_model

    @property
    def control_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """The actuators' control range (every DMC actuator is limited, most to [-1, 1])."""
        ranges = np.asarray(self.env.mj_model.actuator_ctrlrange, np.float32)
        return ranges[:, 0].copy(), ranges[:, 1].copy()


def _to_brax(s) -> State:
    return State(pipeline_state=s.data, obs=s.obs, reward=s.reward, done=s.done, metrics=s.metrics, info=s.info)


def _to_playground(s: State):
    return mjx_env.State(s.pipeline_state, s.obs, s.reward, s.done, s.metrics, s.info)

"""Vectorised envs: auto-reset keeps the real final observation; termination and truncation stay apart."""
import copy

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from pddpg_jax import envs


def test_unknown_env_names_the_valid_ones():
    with pytest.raises(ValueError, match=r"env='antt' is not a known environment; valid: ant, halfcheetah"):
        envs.make_env("antt")


def test_truncation_bootstraps_with_the_true_final_observation():
    base = envs.make_env("fast")
    env = envs.vectorize(base, num_envs=3, episode_length=4)
    state = jax.jit(env.reset)(jax.random.PRNGKey(0))
    step = jax.jit(env.step)
    action = jnp.ones((3, 1))
    for t in range(1, 5):
        prev_obs = state.obs
        state = step(state, action)
        out = envs.step_outputs(state)
        if t < 4:
            np.testing.assert_array_equal(out["done"], 0)
            np.testing.assert_array_equal(out["next_obs"], state.obs)
    # Step 4 hits the time limit: done and truncated, but not terminated ...
    np.testing.assert_array_equal(out["done"], 1)
    np.testing.assert_array_equal(out["terminated"], 0)
    # ... the stored next_obs is where the episode really ended, while the env has moved on to a reset.
    assert not np.allclose(out["next_obs"], state.obs)
    np.testing.assert_array_equal(state.obs, state.info["first_obs"])
    assert np.all(np.asarray(out["next_obs"])[:, 0] > np.asarray(prev_obs)[:, 0])  # fast moves right on a > 0


def test_termination_is_not_truncation():
    base = envs.make_env("inverted_pendulum")
    env = envs.vectorize(base, num_envs=2, episode_length=1000)
    low, high = envs.action_bounds(base)
    np.testing.assert_array_equal(low, [-3.0])
    np.testing.assert_array_equal(high, [3.0])

    @jax.jit
    def rollout(state):
        def step(state, _):
            state = env.step(state, envs.to_env_action(jnp.ones((2, 1)), low, high))
            return state, envs.step_outputs(state)
        return jax.lax.scan(step, state, None, length=60)[1]
    out = rollout(jax.jit(env.reset)(jax.random.PRNGKey(0)))
    done, terminated = np.asarray(out["done"]), np.asarray(out["terminated"])
    assert done.sum() >= 2, "pushing at full force must topple the pole within 60 steps"
    np.testing.assert_array_equal(terminated, done)  # fell over long before the time limit
    first = np.argmax(done[:, 0])
    assert abs(float(out["next_obs"][first, 0, 1])) > 0.2  # the stored final obs is the fallen pole


def test_action_scaling_maps_the_unit_box_onto_the_control_range():
    low, high = np.array([-3.0, 0.0]), np.array([3.0, 1.0])
    np.testing.assert_allclose(envs.to_env_action(jnp.array([[-1.0, -1.0], [0.0, 0.0], [1.0, 1.0]]), low, high),
                               [[-3, 0], [0, 0.5], [3, 1]])


def test_stepping_state_keeps_its_types_so_jitted_loops_do_not_recompile():
    base = envs.make_env("fast")
    env = envs.vectorize(base, num_envs=2, episode_length=3)
    rollout = jax.jit(lambda s: jax.lax.scan(lambda s, _: (env.step(s, jnp.ones((2, 1))), None), s, None, length=4)[0])
    state = jax.jit(env.reset)(jax.random.PRNGKey(0))
    for _ in range(3):
        state = rollout(state)
    assert rollout._cache_size() == 1  # Brax's weak types would make it 2: a silent full recompile


@pytest.mark.parametrize("name", ["fast", "inverted_pendulum"])
def test_observation_size_matches_a_real_reset(name):
    env = envs.make_env(name)
    obs = jax.jit(env.reset)(jax.random.PRNGKey(0)).obs
    assert envs.observation_size(env) == obs.shape[-1] == env.observation_size


@pytest.mark.parametrize("name", [n for n in envs.ENV_NAMES if n != "fast"])
def test_every_named_env_is_built_on_mjx(name):
    env = envs.make_env(name)
    assert env.backend == "mjx" and env.action_size > 0


def test_swimmer_runs_on_mjx_with_its_fluid_drag():
    # Brax's Swimmer refuses backend="mjx"; envs builds it anyway, and MJX must then simulate the
    # model's viscosity and density: without them the same actions move the swimmer differently.
    env = envs.make_env("swimmer")
    no_fluid = copy.copy(env)
    no_fluid.sys = env.sys.tree_replace({"opt.viscosity": 0.0, "opt.density": 0.0})

    def rollout(env):
        state = jax.jit(env.reset)(jax.random.PRNGKey(0))
        step = jax.jit(env.step)
        for _ in range(3):
            state = step(state, jnp.ones(env.action_size))
        return np.asarray(state.obs)

    with_drag, without = rollout(env), rollout(no_fluid)
    assert np.all(np.isfinite(with_drag)) and float(env.sys.opt.viscosity) > 0
    assert np.abs(with_drag - without).max() > 1e-3


def test_solver_settings_are_an_opt_in_on_a_copy():
    default = envs.make_env("halfcheetah")
    fast_solver = envs.with_solver(default, 1, 4)
    assert (fast_solver.sys.opt.iterations, fast_solver.sys.opt.ls_iterations) == (1, 4)
    assert (default.sys.opt.iterations, default.sys.opt.ls_iterations) == (4, 50)  # untouched
    assert envs.make_env("halfcheetah", solver_iterations=2).sys.opt.ls_iterations == 50
    with pytest.raises(ValueError, match="need an env with a Brax system"):
        envs.make_env("fast", solver_iterations=1)

"""Vectorised envs: auto-reset keeps the real final observation; termination and truncation stay apart;
by default a finished env starts its next episode from a fresh random initial state."""
import copy
import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from brax.envs.base import Env, State

from pddpg_jax import env_registry, envs
from pddpg_jax.networks import to_env_action


def test_unknown_env_points_to_the_list_of_valid_ones():
    with pytest.raises(ValueError, match=r"^env='antt' is not valid \(did you mean env=ant\?\); "
                                         r"python -m pddpg_jax.run --list-envs lists the \d+ valid names$"):
        envs.make_env("antt")


def test_make_env_makes_every_registry_name_with_its_sources_maker(monkeypatch):
    made = {key: dataclasses.replace(source, make=lambda task, backend, key=key: (key, task, backend))
            for key, source in env_registry.SOURCES.items()}
    monkeypatch.setattr(env_registry, "SOURCES", made)
    assert [envs.make_env(name) for name in env_registry.names()] == [
        (spec.source, spec.task, "mjx") for spec in env_registry.ENVS.values()]


@pytest.mark.parametrize("reset", envs.RESET_MODES)
def test_truncation_bootstraps_with_the_true_final_observation(reset):
    base = envs.make_env("fast")
    env = envs.vectorize(base, num_envs=3, episode_length=4, reset=reset)
    state = first = jax.jit(env.reset)(jax.random.PRNGKey(0))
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
    np.testing.assert_array_equal(state.obs, first.obs)  # fast always starts at 0
    assert np.all(np.asarray(out["next_obs"])[:, 0] > np.asarray(prev_obs)[:, 0])  # fast moves right on a > 0


@pytest.mark.parametrize("reset", envs.RESET_MODES)
def test_termination_is_not_truncation(reset):
    base = envs.make_env("inverted_pendulum")
    env = envs.vectorize(base, num_envs=2, episode_length=1000, reset=reset)
    low, high = envs.action_bounds(base)
    np.testing.assert_array_equal(low, [-3.0])
    np.testing.assert_array_equal(high, [3.0])

    @jax.jit
    def rollout(state):
        def step(state, _):
            state = env.step(state, to_env_action(jnp.ones((2, 1)), low, high))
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
    np.testing.assert_allclose(to_env_action(jnp.array([[-1.0, -1.0], [0.0, 0.0], [1.0, 1.0]]), low, high),
                               [[-3, 0], [0, 0.5], [3, 1]])


@pytest.mark.parametrize("reset", envs.RESET_MODES)
def test_stepping_state_keeps_its_types_so_jitted_loops_do_not_recompile(reset):
    base = envs.make_env("fast")
    env = envs.vectorize(base, num_envs=2, episode_length=3, reset=reset)
    rollout = jax.jit(lambda s: jax.lax.scan(lambda s, _: (env.step(s, jnp.ones((2, 1))), None), s, None, length=4)[0])
    state = jax.jit(env.reset)(jax.random.PRNGKey(0))
    for _ in range(3):
        state = rollout(state)
    assert rollout._cache_size() == 1  # Brax's weak types would make it 2: a silent full recompile
    reset_state = jax.eval_shape(env.reset, jax.random.PRNGKey(0))
    assert jax.tree.structure(reset_state) == jax.tree.structure(state)
    assert all(a.dtype == b.dtype and a.shape == b.shape and not b.weak_type
               for a, b in zip(jax.tree.leaves(reset_state), jax.tree.leaves(state)))


def test_an_unknown_reset_mode_names_the_valid_ones():
    assert envs.RESET_MODES == ("fresh", "ahead")
    with pytest.raises(ValueError, match=r"reset='last' is not a reset mode; valid: fresh, ahead"):
        envs.vectorize(envs.make_env("fast"), num_envs=2, episode_length=3, reset="last")


def _episode_starts(name, reset, num_envs=2, episode_length=3, episodes=3, seed=0):
    """(q, obs) of each env at the start of each of `episodes` episodes (zero actions, so only the
    time limit ends them): arrays of shape (episodes, num_envs, ...)."""
    env = envs.vectorize(envs.make_env(name), num_envs, episode_length, reset=reset)

    @jax.jit
    def rollout(state):
        def step(state, _):
            state = env.step(state, jnp.zeros((num_envs, env.action_size)))
            return state, (state.pipeline_state.q, state.obs, state.done)
        return jax.lax.scan(step, state, None, length=episode_length * (episodes - 1))[1]

    state = jax.jit(env.reset)(jax.random.PRNGKey(seed))
    q, obs, done = map(np.asarray, rollout(state))
    ends = np.arange(episode_length - 1, len(done), episode_length)
    np.testing.assert_array_equal(np.flatnonzero(done[:, 0]), ends)  # truncations only
    return (np.concatenate([np.asarray(state.pipeline_state.q)[None], q[ends]]),
            np.concatenate([np.asarray(state.obs)[None], obs[ends]]))


def _all_differ(x):
    """Every pair of rows of x (axis 0) differs in every env (axis 1)."""
    return all(np.abs(x[i] - x[j]).reshape(x.shape[1], -1).max(-1).min() > 1e-6
               for i in range(len(x)) for j in range(i))


@pytest.mark.parametrize("reset", envs.RESET_MODES)
def test_reacher_chases_a_fresh_goal_every_episode(reset):
    # Brax's reacher keeps its goal in the state: the target body's two slide joints, q[2:4]
    # (obs[4:6]), drawn in a disc of radius 0.2 by reset.
    q, obs = _episode_starts("reacher", reset)
    goals = q[..., 2:4]
    np.testing.assert_array_equal(obs[..., 4:6], goals)  # the observation shows the episode's goal
    assert np.all(np.linalg.norm(goals, axis=-1) <= 0.2 + 1e-6)
    assert _all_differ(goals[0][:, None])  # the envs of one batch chase different goals
    if reset == "fresh":
        assert _all_differ(goals), goals
        q_again, _ = _episode_starts("reacher", reset)  # the key stream is a function of the reset key
        np.testing.assert_array_equal(q_again, q)
    else:  # ahead, never redrawn here: a new goal after the first episode, then that one again
        assert _all_differ(goals[:2]), goals
        np.testing.assert_array_equal(goals[2], goals[1])


@pytest.mark.parametrize("reset", envs.RESET_MODES)
def test_each_episode_starts_from_a_fresh_random_state(reset):
    base = envs.make_env("inverted_pendulum")
    q, obs = _episode_starts("inverted_pendulum", reset)
    np.testing.assert_array_less(np.abs(q - np.asarray(base.sys.init_q)), 0.01 + 1e-6)  # reset's noise
    if reset == "fresh":
        assert _all_differ(q), q
        assert _all_differ(obs), obs
    else:  # ahead, never redrawn here
        assert _all_differ(q[:2]) and _all_differ(obs[:2]), q
        np.testing.assert_array_equal(q[2], q[1])


class _Counter(Env):
    """No physics: obs = (a uniform draw made by reset, steps so far), the steps also in info["t"]."""

    def reset(self, rng):
        obs = jnp.stack([jax.random.uniform(rng), 0.0])
        return State(None, obs, jnp.zeros(()), jnp.zeros(()), {}, {"t": jnp.zeros((), jnp.int32)})

    def step(self, state, action):
        t = state.info["t"] + 1
        return state.replace(obs=state.obs.at[1].set(t), reward=action.sum(), info={**state.info, "t": t})

    observation_size = property(lambda self: 2)
    action_size = property(lambda self: 1)
    backend = property(lambda self: "none")


def test_fresh_reset_restarts_the_base_envs_own_info_and_its_key_stream_is_reproducible():
    env = envs.vectorize(_Counter(), num_envs=3, episode_length=2, reset="fresh")

    @jax.jit
    def rollout(state):
        def step(state, _):
            state = env.step(state, jnp.ones((3, 1)))
            return state, (state.obs, state.info["final_obs"], state.info["t"], state.done, state.info["steps"])
        return jax.lax.scan(step, state, None, length=6)

    state = jax.jit(env.reset)(jax.random.PRNGKey(3))
    end, (obs, final_obs, t, done, steps) = rollout(state)
    np.testing.assert_array_equal(done[:, 0], [0, 1, 0, 1, 0, 1])
    np.testing.assert_array_equal(t[:, 0], [1, 0, 1, 0, 1, 0])  # the env's own counter restarts too
    np.testing.assert_array_equal(obs[:, 0, 1], [1, 0, 1, 0, 1, 0])
    np.testing.assert_array_equal(final_obs[:, 0, 1], [1, 2, 1, 2, 1, 2])  # the real last obs, t = 2
    np.testing.assert_array_equal(steps[:, 0], [1, 2, 1, 2, 1, 2])  # EpisodeWrapper's counter restarts
    draws = np.concatenate([np.asarray(state.obs)[None, :, 0], obs[1::2, :, 0]])  # each episode's draw
    assert len(np.unique(draws)) == draws.size  # fresh in every episode and every env
    np.testing.assert_array_equal(final_obs[1::2, :, 0], draws[:-1])  # an episode keeps its draw
    # Deterministic given the reset key, and resumable: the key stream lives in the state.
    jax.tree.map(np.testing.assert_array_equal, rollout(state), (end, (obs, final_obs, t, done, steps)))
    half = jax.jit(lambda s: jax.lax.scan(lambda s, _: (env.step(s, jnp.ones((3, 1))), None), s, None, length=3)[0])
    jax.tree.map(np.testing.assert_array_equal, half(half(state)), end)
    other = rollout(jax.jit(env.reset)(jax.random.PRNGKey(4)))[1][0]
    assert not np.any(np.asarray(other)[1::2, :, 0] == obs[1::2, :, 0])


def test_ahead_reset_starts_each_chunks_episodes_from_states_drawn_at_its_start():
    env = envs.vectorize(_Counter(), num_envs=3, episode_length=2, reset="ahead")

    @jax.jit
    def chunk(state):  # as train.run_chunk: draw ahead, then 4 steps (two episodes)
        def step(state, _):
            state = env.step(state, jnp.ones((3, 1)))
            return state, (state.obs, state.info["final_obs"], state.info["t"], state.done)
        return jax.lax.scan(step, envs.draw_ahead(env, state), None, length=4)

    state = jax.jit(env.reset)(jax.random.PRNGKey(3))
    mid, (obs1, final1, t1, done1) = chunk(state)
    end, (obs2, final2, t2, done2) = chunk(mid)
    np.testing.assert_array_equal(done1[:, 0], [0, 1, 0, 1])
    np.testing.assert_array_equal(t1[:, 0], [1, 0, 1, 0])  # the env's own counter restarts
    np.testing.assert_array_equal(final1[:, 0, 1], [1, 2, 1, 2])  # the real last obs, t = 2
    # Within a chunk, both restarts take the state drawn at its start; the next chunk draws anew.
    np.testing.assert_array_equal(obs1[1, :, 0], obs1[3, :, 0])
    np.testing.assert_array_equal(obs2[1, :, 0], obs2[3, :, 0])
    draws = np.stack([np.asarray(state.obs)[:, 0], obs1[1, :, 0], obs2[1, :, 0]])
    assert len(np.unique(draws)) == draws.size, draws  # every env, every chunk: a new draw
    np.testing.assert_array_equal(final2[1, :, 0], obs1[3, :, 0])  # an episode keeps its draw
    jax.tree.map(np.testing.assert_array_equal, chunk(mid), (end, (obs2, final2, t2, done2)))  # reproducible
    # Any other mode's envs pass through draw_ahead untouched.
    fresh = envs.vectorize(_Counter(), num_envs=3, episode_length=2, reset="fresh")
    s = jax.jit(fresh.reset)(jax.random.PRNGKey(3))
    assert envs.draw_ahead(fresh, s) is s


@pytest.mark.parametrize("name", ["fast", "inverted_pendulum"])
def test_observation_size_matches_a_real_reset(name):
    env = envs.make_env(name)
    obs = jax.jit(env.reset)(jax.random.PRNGKey(0)).obs
    assert envs.observation_size(env) == obs.shape[-1] == env.observation_size


@pytest.mark.parametrize("name", [n for n in env_registry.names("brax") if n != "fast"])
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

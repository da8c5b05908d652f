"""Env sources by name (pddpg_jax.sources): each adapter's rollouts are its source env's own, step for
step (same keys, same actions) and across episode ends; the time limits, terminations, action bounds
and env-group defaults are the sources' own; names and a missing extra are one line."""
import contextlib
import importlib.util
import io

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import yaml

from pddpg_jax import cli_config, env_registry, envs
from pddpg_jax.config import Config, ConfigError

gymnax = pytest.importorskip("gymnax")
with contextlib.redirect_stdout(io.StringIO()):  # "Failed to import warp": Playground runs on MJX's JAX impl
    playground = pytest.importorskip("mujoco_playground")
    from pddpg_jax.sources import dmc

NUM_ENVS = 2
ENV_CONF = cli_config.CONF_DIR / "env"


def _assert_same_step(ours, ref_reward, ref_final_obs):
    """The step's reward and the obs it ended in (the real one, before any reset) are the source's."""
    out = envs.step_outputs(ours)
    np.testing.assert_allclose(out["reward"], ref_reward, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(out["next_obs"], ref_final_obs, rtol=1e-6, atol=1e-6)
    return out


def _check_fresh_start(first_obs, obs, done):
    """An env that just ended starts again from a new random state, not from its first one."""
    ended = np.asarray(done, bool)
    assert np.abs(np.asarray(obs)[ended] - np.asarray(first_obs)[ended]).max(-1).min() > 1e-4


def _gymnax_policy(env_id, obs, key):
    if env_id == "MountainCarContinuous-v0":  # push along the velocity: reaches the flag, so it terminates
        return jnp.where(obs[:, 1:2] >= 0, 1.0, -1.0)
    return jax.random.uniform(key, (NUM_ENVS, 1), minval=-2.5, maxval=2.5)  # beyond the bounds: gymnax clips


@pytest.mark.parametrize("env_id, steps, ends", [("Pendulum-v1", 300, "truncation"),
                                                 ("MountainCarContinuous-v0", 300, "termination")])
def test_gymnax_rollouts_are_gymnax_own_across_episode_ends(env_id, steps, ends):
    env = envs.make_env(f"gymnax/{env_id}")
    source, params = gymnax.make(env_id)
    ours = envs.vectorize(env, NUM_ENVS, episode_length=env.max_steps_in_episode)
    step, ref_step = jax.jit(ours.step), jax.jit(jax.vmap(source.step, in_axes=(0, 0, 0, None)))
    key = jax.random.PRNGKey(0)
    state = jax.jit(ours.reset)(key)
    ref_obs, ref_state = jax.vmap(source.reset, in_axes=(0, None))(jax.random.split(key, NUM_ENVS), params)
    np.testing.assert_array_equal(state.obs, ref_obs)  # the same keys give the same first states
    first_obs, kinds = state.obs, set()
    for t in range(steps):
        action = _gymnax_policy(env_id, state.obs, jax.random.fold_in(key, t))
        state = step(state, action)
        ref_obs, ref_next, ref_reward, ref_terminated, ref_truncated, info = ref_step(
            jax.random.split(jax.random.fold_in(key, 10_000 + t), NUM_ENVS), ref_state, action, params)
        out = _assert_same_step(state, ref_reward, info["final_observation"])
        np.testing.assert_array_equal(out["done"], ref_terminated | ref_truncated)
        np.testing.assert_array_equal(out["terminated"], ref_terminated)  # a time limit is no termination
        done = np.asarray(out["done"], bool)
        if done.any():
            kinds |= {"termination" if term else "truncation" for term in np.asarray(ref_terminated)[done]}
            _check_fresh_start(first_obs, state.obs, done)
            assert np.all(np.asarray(state.pipeline_state.time)[done] == 0)
            # gymnax reset its own copy with its own key: carry on from our (fresh, gymnax-drawn) reset
            ref_next = jax.tree.map(lambda a, b: jnp.where(jnp.asarray(done).reshape((-1,) + (1,) * (a.ndim - 1)),
                                                           a, b), state.pipeline_state, ref_next)
            np.testing.assert_allclose(jax.vmap(source.get_obs)(ref_next), state.obs, rtol=1e-6, atol=1e-6)
        ref_state = ref_next
    assert ends in kinds, kinds


def test_dmc_rollouts_are_playgrounds_own_across_episode_ends():
    # cartpole_balance: the cheapest task to compile; 100-step episodes so that 250 steps cross two ends
    episode_length, steps = 100, 250
    env = envs.make_env("dmc/cartpole_balance")
    source = dmc.load("CartpoleBalance")
    ours = envs.vectorize(env, NUM_ENVS, episode_length=episode_length)
    step, ref_step = jax.jit(ours.step), jax.jit(jax.vmap(source.step))
    key = jax.random.PRNGKey(0)
    state = jax.jit(ours.reset)(key)
    ref = jax.jit(jax.vmap(source.reset))(jax.random.split(key, NUM_ENVS))
    np.testing.assert_array_equal(state.obs, ref.obs)
    first_obs = state.obs
    for t in range(steps):
        action = jax.random.uniform(jax.random.fold_in(key, t), (NUM_ENVS, 1), minval=-1.0, maxval=1.0)
        state = step(state, action)
        ref = ref_step(ref, action)
        out = _assert_same_step(state, ref.reward, ref.obs)
        np.testing.assert_array_equal(ref.done, 0)  # DMC never terminates
        ended = (t + 1) % episode_length == 0
        np.testing.assert_array_equal(out["done"], float(ended))
        np.testing.assert_array_equal(out["terminated"], 0)
        if ended:
            _check_fresh_start(first_obs, state.obs, out["done"])
            ref = ref.replace(data=state.pipeline_state, obs=state.obs)  # continue from our fresh reset


def test_bounds_and_sizes_are_the_sources_own():
    pendulum = envs.make_env("gymnax/Pendulum-v1")
    assert (envs.observation_size(pendulum), pendulum.action_size) == (3, 1)
    np.testing.assert_array_equal(envs.action_bounds(pendulum), ([[-2.0], [2.0]]))
    cheetah = envs.make_env("dmc/cheetah_run")
    assert (envs.observation_size(cheetah), cheetah.action_size) == (17, 6)
    np.testing.assert_array_equal(envs.action_bounds(cheetah), (-np.ones(6), np.ones(6)))


def _group(name):
    return yaml.safe_load((ENV_CONF / f"{name}.yaml").read_text())


def test_every_dmc_task_has_a_group_with_playgrounds_episode_length_action_repeat_and_discount():
    from mujoco_playground.config import dm_control_suite_params
    tasks = {env_registry.ENVS[name].task: name for name in env_registry.names("dmc")}
    assert sorted(tasks) == sorted(playground.registry.dm_control_suite.ALL_ENVS)
    for task, name in tasks.items():
        group, sac = env_registry.group(name), dm_control_suite_params.brax_sac_config(task)
        assert name == f"dmc/{env_registry.snake_case(task)}" == group["env"]["name"]
        assert group["env"]["episode_length"] == dmc.default_config(task).episode_length == 1000
        # Playground's config means action repeat 4 for the pendulum, but misspells its name
        assert group["env"]["action_repeat"] == (4 if task == "PendulumSwingup" else sac.action_repeat)
        assert group["agent"]["gamma"] == sac.discounting


@pytest.mark.parametrize("env_id", [env_registry.ENVS[name].task for name in env_registry.names("gymnax")])
def test_gymnax_groups_keep_gymnax_time_limits(env_id):
    group = _group(f"gymnax/{env_id}")
    assert group["env"]["name"] == f"gymnax/{env_id}"
    assert group["env"]["episode_length"] == gymnax.make(env_id)[1].max_steps_in_episode


def test_the_command_line_lists_and_takes_every_source_name():
    source_names = env_registry.names("dmc") + env_registry.names("gymnax")
    assert set(source_names) <= set(cli_config.group_options("env"))
    assert all(name in cli_config.help_text() for name in source_names)
    cfg, _, _, resolved = cli_config.parse(["env=dmc/cheetah_run"])
    assert (cfg.env.name, cfg.env.episode_length, cfg.agent.gamma) == ("dmc/cheetah_run", 1000, 0.99)
    assert resolved["choices"]["env"] == "dmc/cheetah_run"
    cfg = cli_config.parse(["env=gymnax/Pendulum-v1", "preset=paper"])[0]
    assert cfg.env.episode_length == 200  # the paper's gym time limits: Pendulum-v1's is 200
    with pytest.raises(cli_config.UsageError, match=r"^env='dmc/cheetah_rn' is not valid \(did you mean "
                                                    r"env=dmc/cheetah_run\?\); python -m pddpg_jax.run --list-envs"):
        cli_config.parse(["env=dmc/cheetah_rn"])


def test_playgrounds_own_names_are_pointed_to_ours():
    for task in playground.registry.dm_control_suite.ALL_ENVS:
        ours = f"dmc/{env_registry.snake_case(task)}"
        for given in (f"dmc/{task}", task):
            with pytest.raises(cli_config.UsageError, match=rf"^env='{given}' is not valid \(its name here is "
                                                            rf"env={ours}\); python -m pddpg_jax.run --list-envs"):
                cli_config.parse([f"env={given}"])


def test_a_missing_extra_is_one_line_naming_the_pip_command(monkeypatch):
    find_spec = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "gymnax" else find_spec(name, *a))
    with pytest.raises(ConfigError, match=r"^env=gymnax/Pendulum-v1 needs the gymnax package: "
                                          r"pip install -e '\.\[gymnax\]'$"):
        Config(env="gymnax/Pendulum-v1")
    with pytest.raises(env_registry.MissingExtra, match=r"pip install -e '\.\[gymnax\]'"):
        envs.make_env("gymnax/Pendulum-v1")
    with pytest.raises(cli_config.UsageError, match=r"^env=gymnax/Pendulum-v1 needs the gymnax package"):
        cli_config.parse(["env=gymnax/Pendulum-v1"])
    assert env_registry.missing_extra("dmc/cheetah_run") is None


def test_solver_settings_are_refused_for_source_envs():
    with pytest.raises(ConfigError, match=r"env='dmc/cheetah_run' with backend='mjx' has none"):
        Config(env={"name": "dmc/cheetah_run", "ls_iterations": 4})

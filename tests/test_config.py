"""Config: the YAML defaults the CLI uses are the library's defaults; validation names the bad field."""
import dataclasses

import pytest

import pddpg_jax as pj
from pddpg_jax.cli_config import RunOptions, compose, split


def test_cli_defaults_equal_library_defaults():
    cfg, run, resume = split(compose([]))
    assert cfg == pj.Config(env="ant", noise="adaptive")
    assert run == RunOptions() and resume is None


@pytest.mark.parametrize("noise", ["none", "gaussian", "ou", "adaptive"])
def test_noise_groups_set_their_kind_and_library_defaults(noise):
    cfg, _, _ = split(compose([f"noise={noise}", "algo=ddpg", "env=hopper"]))
    assert cfg.noise == pj.NoiseConfig(kind=noise) and cfg.env.name == "hopper" and not cfg.replay.prioritized


def test_shorthands_and_replace():
    cfg = pj.Config(env="hopper", noise="ou", train={"num_envs": 8})
    assert cfg.env == pj.EnvConfig(name="hopper") and cfg.noise.kind == "ou" and cfg.train.num_envs == 8
    assert cfg.replace(replay={"alpha": 0.3}).replay.alpha == 0.3
    assert cfg.replace(env={"reset": "ahead"}).env.reset == "ahead"


def test_every_noise_kind_trains_the_same_networks():
    """The networks a trainer really builds and initialises, not a rebuild of them here."""
    import jax
    from helpers import small_config
    kinds = ("none", "gaussian", "ou", "adaptive")
    trainers = {kind: pj.make_trainer(small_config(kind)) for kind in kinds}
    nets = {kind: trainers[kind].networks for kind in kinds}
    assert len(set(nets.values())) == 1 and nets["none"].actor.layer_norm and nets["none"].critic.layer_norm
    agents = {kind: jax.eval_shape(trainers[kind].init, jax.random.PRNGKey(0)).agent for kind in kinds}
    for part in ("actor", "critic", "target_actor", "target_critic"):
        shapes = {kind: jax.tree.map(lambda x: (x.shape, x.dtype), getattr(agents[kind], part)) for kind in kinds}
        assert all(shapes[kind] == shapes["none"] for kind in kinds), part


@pytest.mark.parametrize("kwargs, message", [
    (dict(noise="loud"), "noise='loud' is not a noise kind; valid: none, gaussian, ou, adaptive"),
    (dict(env="antt"), r"env='antt' is not valid \(did you mean env=ant\?\); python -m pddpg_jax.run --list-envs"),
    (dict(replay={"alpha": -0.1}), r"replay.alpha=-0.1 must be in \[0, 1\]"),
    (dict(agent={"tau": 1.5}), r"agent.tau=1.5 must be in \(0, 1\]"),
    (dict(train={"batch_size": 10, "num_envs": 2}, replay={"capacity": 5}), "train.batch_size=10 must be <= replay.capacity=5"),
    (dict(train={"nope": 1}), "unknown key 'train.nope'"),
    (dict(train={"num_envs": 2.5}), "train.num_envs=2.5 is not an integer"),
    (dict(env={"name": "fast", "solver_iterations": 1}), "env.solver_iterations / env.ls_iterations set the MJX solver"),
    (dict(env={"name": "ant", "ls_iterations": -1}), r"env.ls_iterations=-1 must be >= 0"),
    (dict(env={"reset": "last"}), "env.reset='last' is not valid; valid: fresh, ahead"),
    (dict(replay={"weights_max": "max"}), "replay.weights_max='max' is not valid; valid: buffer, batch"),
    (dict(agent={"critic_action_layer": 2}), r"agent.critic_action_layer=2 must be in \[0, 1\]"),
    (dict(train={"total_steps": 5000}), "train.learning_starts=100000 must be < train.total_steps=5000"),
])
def test_validation_messages(kwargs, message):
    with pytest.raises(pj.ConfigError, match=message):
        pj.Config(**kwargs)


def test_hyperparams_are_the_traced_scalars():
    hp = pj.hyperparams(pj.Config(replay={"alpha": 0.5, "prioritized": True}))
    assert float(hp.alpha) == 0.5
    assert float(pj.hyperparams(pj.Config(replay={"prioritized": False})).alpha) == 0.0
    assert {f.name for f in dataclasses.fields(hp)} >= {"gamma", "tau", "actor_lr", "critic_lr", "alpha", "beta0", "sigma"}


def test_an_env_object_is_recognised_without_evaluating_its_properties():
    class CountingEnv:  # Brax's observation_size property runs a reset: Config must not call it
        calls = 0
        action_size = 1

        def reset(self, rng): ...

        def step(self, state, action): ...

        @property
        def observation_size(self):
            CountingEnv.calls += 1
            return 3

    env = CountingEnv()
    assert pj.Config(env=env).env.name is env
    assert CountingEnv.calls == 0


def test_every_env_name_resolves_through_the_command_line_to_its_registry_group():
    from pddpg_jax import env_registry
    from pddpg_jax.cli_config import CONF_DIR
    root = CONF_DIR / "env"
    recipes = {p.relative_to(root).with_suffix("").as_posix() for p in root.rglob("*.yaml")}
    assert recipes == {name for name in env_registry.names() if env_registry.group(name) is None}  # each group once
    for name in env_registry.names():
        resolved = compose([f"env={name}"])
        assert resolved["choices"]["env"] == name and split(resolved)[0].env.name == name  # split validates the Config
        for section, values in (env_registry.group(name) or {}).items():
            assert {key: resolved[section][key] for key in values} == values, name


def test_preset_paper_is_baselines_ddpg_on_every_env():
    from pddpg_jax.env_registry import names
    lengths = {"reacher": 50, "pusher": 100}
    configs = {env: split(compose([f"env={env}", "preset=paper"]))[0] for env in names("brax") if env != "fast"}
    for env, cfg in configs.items():
        assert cfg.env.episode_length == lengths.get(env, 1000), env
        # Nothing an env group sets survives the preset: all else is the same for every env, but the line
        # search of the envs whose trajectories 4 steps leave unchanged, and the envs per run a task's grid
        # was timed at (the same 0.5 updates per env step, one chunk one epoch: only how they are batched).
        t = cfg.train
        assert t.updates_per_iteration * 2 == t.num_envs and t.num_envs * t.iterations_per_chunk == 2000, env
        batching = {"num_envs": 80, "updates_per_iteration": 40, "iterations_per_chunk": 25}
        same = cfg.replace(env={"name": "ant", "episode_length": 1000, "ls_iterations": 0}, train=batching)
        assert same == configs["ant"].replace(train=batching), env
    a, t, r, n = (getattr(configs["ant"], k) for k in ("agent", "train", "replay", "noise"))
    assert (a.actor_hidden, a.critic_hidden, a.critic_action_layer, a.layer_norm) == ((64, 64), (64, 64), 1, True)
    assert (a.gamma, a.tau, a.actor_lr, a.critic_lr, a.critic_l2) == (0.99, 0.01, 1e-4, 1e-3, 1e-2)
    assert (a.obs_clip, a.actor_after_critic, n.sigma, n.adapt_every, t.batch_size) == (5.0, False, 0.2, 50, 64)
    assert (r.alpha, r.beta0, r.eps, r.capacity) == (0.6, 0.4, 1e-6, 1_000_000)
    assert t.updates_per_iteration / t.num_envs == 50 / 100  # baselines: 50 updates per 100 env steps
    assert t.num_envs * t.iterations_per_chunk == t.epoch_steps == 2000  # one chunk is one epoch
    assert t.total_steps == 1000 * t.epoch_steps and t.learning_starts == 0
    assert split(compose(["env=hopper", "preset=paper", "algo=ddpg"]))[0].replay.prioritized is False
    # Closer to baselines where it changes the comparison (issue 22 item 3).
    assert (a.bootstrap_time_limits, a.obs_var_floor, a.initializers, a.matmul_precision) == (False, 1e-2, "tf", "float32")
    assert (n.perturbed_copy, n.adapt_batch, r.method) == (False, "uniform", "blocks")


def test_the_costly_solvers_cut_only_the_line_search_in_both_presets():
    for env in ("halfcheetah", "hopper", "walker2d", "humanoidstandup"):
        for preset in ("mjx", "paper"):  # the same trajectories (results/env_step.md), so the paper's too
            e = split(compose([f"env={env}", f"preset={preset}"]))[0].env
            assert (e.solver_iterations, e.ls_iterations) == (0, 4), (env, preset)  # own iterations, 4 line-search
    assert split(compose(["env=pusher", "preset=paper"]))[0].env.ls_iterations == 0
    assert split(compose(["env=ant"]))[0].env.ls_iterations == 0  # Brax's own 1 and 4 already


def test_the_small_envs_take_the_quick_looks_cpu_recipe():
    ip = split(compose(["env=inverted_pendulum"]))[0]
    idp, reacher = (split(compose([f"env={env}"]))[0] for env in ("inverted_double_pendulum", "reacher"))
    assert idp.replace(env={"name": "inverted_pendulum"}) == ip
    # reacher: Gymnasium's 50-step episodes, a shorter horizon and a longer run (it learns no other way here)
    assert (reacher.env.episode_length, reacher.agent.gamma, reacher.train.total_steps) == (50, 0.95, 100_000)
    assert reacher.replace(env={"name": "inverted_pendulum", "episode_length": 1000}, agent={"gamma": 0.99},
                           train={"total_steps": 40_000, "iterations_per_chunk": 250}) == ip
    # a CPU-sized run whose curve has 20 evaluations (the README's quick look), not ant's GPU defaults
    assert (ip.train.num_envs, ip.train.total_steps, ip.agent.actor_hidden) == (8, 40_000, (64, 64))
    for cfg in (ip, reacher):
        assert sum(bool(cfg.evaluation_due(chunk)) for chunk in range(cfg.num_chunks)) == 20


def test_hyperparams_declares_exactly_the_knobs_marked_traced():
    import dataclasses
    from pddpg_jax.config import TRACED_FIELDS, Hyperparams
    assert [f.name for f in dataclasses.fields(Hyperparams)] == list(TRACED_FIELDS)

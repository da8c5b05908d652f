"""preset=paper's options that follow baselines' DDPG (issue 22 item 3), each on its own."""
import jax
import jax.numpy as jnp
import numpy as np

import pddpg_jax as pj
from helpers import small_config
from pddpg_jax import networks, noise, normalization, replay, variants
from pddpg_jax.cli_config import compose, split
from pddpg_jax.train import adaptation_states, buffer_layout, iteration, make_parts, stored_obs

PAPER = split(compose(["env=hopper", "preset=paper"]))[0]  # preset=paper's options, read from the preset itself


def test_time_limit_ends_are_stored_as_terminal_only_when_asked():
    # `fast` never terminates: every episode ends by its 12-step time limit.
    def stored(bootstrap):
        cfg = small_config("gaussian", total_steps=160, iterations_per_chunk=20).replace(
            agent={"bootstrap_time_limits": bootstrap})
        trainer = pj.make_trainer(cfg)
        state, _ = jax.jit(trainer.run_chunk)(jax.jit(trainer.init)(jax.random.PRNGKey(0)))
        return np.asarray(state.replay.storage["terminated"][:160])
    assert stored(True).sum() == 0
    terminal = stored(False)  # 8 envs x 20 steps: each env's steps 12 end an episode
    assert terminal.sum() == 8 and set(np.flatnonzero(terminal) // 8) == {11}


def _actor():
    actor = networks.Actor(2, (8,), layer_norm=True)
    return actor, actor.init(jax.random.PRNGKey(0), jnp.zeros((1, 3)))


def test_a_held_copy_acts_until_its_env_starts_anew():
    actor, params = _actor()
    explore = noise.make("adaptive", actor.apply, 4, 2, perturbed_copy=True)
    hp = pj.hyperparams(pj.Config(noise="adaptive"))
    state = explore.init(jax.random.PRNGKey(1), params, hp)
    obs = jax.random.normal(jax.random.PRNGKey(2), (4, 3))
    first, _ = explore.act(state, None, params, obs, hp)
    eps = noise.sample_perturbations(jax.random.PRNGKey(1), params, 4)
    expected = jnp.stack([actor.apply(noise.perturb(params, jax.tree.map(lambda e: e[i], eps), 0.2), obs[i:i + 1])[0]
                          for i in range(4)])
    np.testing.assert_allclose(first, expected, rtol=1e-5, atol=1e-6)
    newer = jax.tree.map(lambda p: p + 0.5, params)  # the actor learns: the copies do not follow
    np.testing.assert_allclose(explore.act(state, None, newer, obs, hp)[0], first, rtol=1e-6)
    # env 1's episode starts: its copy is retaken from the current actor; the others keep theirs.
    done = jnp.array([0.0, 1.0, 0.0, 0.0])
    state = explore.on_episode_end(state, jax.random.PRNGKey(3), newer, done, hp)
    after, _ = explore.act(state, None, newer, obs, hp)
    np.testing.assert_allclose(np.asarray(after)[[0, 2, 3]], np.asarray(first)[[0, 2, 3]], rtol=1e-6)
    fresh = noise.held_copies(newer, noise.sample_perturbations(jax.random.PRNGKey(3), newer, 4), 0.2)
    np.testing.assert_allclose(after[1], actor.apply(jax.tree.map(lambda c: c[1], fresh), obs[1:2])[0], rtol=1e-5)
    # LayerNorm parameters are copied, not perturbed.
    np.testing.assert_array_equal(fresh["params"]["MLP_0"]["LayerNorm_0"]["scale"][1],
                                  newer["params"]["MLP_0"]["LayerNorm_0"]["scale"])
    # Adapting sigma leaves the held copies alone: they change only where an episode starts.
    state = explore.adapt(state, jax.random.PRNGKey(10), newer, obs, hp)
    state = explore.on_episode_end(state, jax.random.PRNGKey(4), newer, jnp.zeros(4), hp)
    np.testing.assert_allclose(explore.act(state, None, newer, obs, hp)[0], after, rtol=1e-6)


def test_sigma_is_adapted_on_a_uniform_batch_whatever_the_priorities():
    cfg = small_config("adaptive").replace(noise={"adapt_batch": "uniform"}, agent={"normalize_observations": False})
    parts = make_parts(cfg)
    state = jax.jit(lambda k: pj.make_trainer(cfg).init(k))(jax.random.PRNGKey(0))
    buffer = replay.prioritized(cfg.replay.capacity, alpha=1.0, **buffer_layout(cfg))
    obs = jnp.arange(512, dtype=jnp.float32)[:, None] * jnp.ones((1, parts.obs_size))
    stored = buffer.add(state.replay, {**jax.tree.map(lambda x: jnp.zeros((512,) + x.shape[1:], x.dtype),
                                                      state.replay.storage), "obs": obs, "next_obs": obs})
    stored = buffer.update(stored, jnp.arange(512), jnp.where(jnp.arange(512) == 0, 1e6, 0.0))  # slot 0 holds all
    state = state.replace(replay=stored)
    batch_obs = jnp.zeros((16, parts.obs_size))
    states = adaptation_states(parts, stored_obs(parts, state), state.normalizer, state.hparams,
                               jax.random.PRNGKey(1), batch_obs)
    rows = np.asarray(states[:, 0])
    assert len(set(rows)) > 10 and rows.max() > 100  # drawn over the whole buffer, not by priority
    train_parts = parts._replace(cfg=cfg.replace(noise={"adapt_batch": "train"}))
    assert adaptation_states(train_parts, None, state.normalizer, state.hparams, jax.random.PRNGKey(1),
                             batch_obs) is batch_obs


def test_the_std_floor_keeps_a_still_feature_from_being_blown_up():
    stats = normalization.update(normalization.init(2), jnp.array([[0.0, 0.0], [2.0, 1e-3]]))
    x = jnp.array([[1.0, 1e-3]])
    np.testing.assert_allclose(normalization.normalize(stats, x, 5.0, var_floor=1e-2), [[0.0, 0.005]], rtol=1e-5)
    assert float(normalization.normalize(stats, x, 5.0)[0, 1]) > 0.9  # sqrt(var + 1e-8): a 200 times larger input


def test_tf_initializers_are_baselines():
    actor = networks.Actor(3, (64, 64), layer_norm=True, initializers="tf")
    p = actor.init(jax.random.PRNGKey(0), jnp.zeros((1, 17)))["params"]
    hidden = p["MLP_0"]["Dense_0"]
    limit = np.sqrt(6 / (17 + 64))  # glorot uniform
    assert np.abs(hidden["kernel"]).max() <= limit and np.abs(hidden["kernel"]).max() > 0.9 * limit
    np.testing.assert_array_equal(hidden["bias"], 0.0)
    assert np.abs(p["Dense_0"]["kernel"]).max() <= 3e-3
    np.testing.assert_array_equal(p["Dense_0"]["bias"], 0.0)
    flax_final = networks.Actor(3, (64, 64)).init(jax.random.PRNGKey(0), jnp.zeros((1, 17)))["params"]["Dense_0"]
    assert np.abs(flax_final["bias"]).max() > 0  # the library's default keeps its small random final bias


def test_a_held_copy_is_held_for_its_whole_episode_and_retaken_at_the_next():
    # noise.perturbed_copy on the `fast` env (12-step episodes, all 8 envs in step) with 4 updates per env
    # step: 48 updates per episode, so a copy retaken by the updates would change mid-episode.
    cfg = small_config("adaptive", updates_per_iteration=4, learning_starts=16).replace(
        noise={"perturbed_copy": True})
    parts = make_parts(cfg)
    step = jax.jit(lambda s: iteration(parts, s, None)[0])
    state = jax.jit(pj.make_trainer(cfg).init)(jax.random.PRNGKey(0))
    copies = [state.noise.perturbation]
    for _ in range(30):
        state = step(state)
        copies.append(state.noise.perturbation)
    changed = [not all(np.array_equal(a, b) for a, b in zip(jax.tree.leaves(x), jax.tree.leaves(y)))
               for x, y in zip(copies, copies[1:])]
    # copies[k] acts at env step k + 1; episodes end at env steps 12 and 24 (each env's), and only then
    assert [k + 1 for k, c in enumerate(changed) if c] == [12, 24]
    assert int(state.updates) > 48  # the actor learned all along, so a copy that followed it would have shown
    kernel = lambda c: np.asarray(c["params"]["MLP_0"]["Dense_0"]["kernel"])
    assert not np.allclose(kernel(copies[12]), kernel(copies[11]))  # every env's copy was retaken


def _dot_precisions(lowered_text: str) -> list[str]:
    """The precision of every matrix product in a lowered program ("default" where none is set)."""
    dots = [line for line in lowered_text.splitlines() if "stablehlo.dot_general" in line]
    return ["HIGHEST" if "HIGHEST" in line else "default" for line in dots]


def test_one_switch_sets_the_precision_of_every_matrix_product_of_the_program():
    # The grid program runs every noise kind's acting, both samplers, parameter noise's distance and
    # the updates; evaluation and init are the trainer's other functions.
    def precisions(precision):
        cfg = small_config("adaptive").replace(agent={"matmul_precision": precision}, noise={"adapt_batch": "uniform"})
        trainer = pj.make_trainer(cfg, variants=variants.runs_of(variants.VARIANTS, 1))
        keys = jax.random.split(jax.random.PRNGKey(0), len(variants.VARIANTS))
        state = jax.eval_shape(trainer.init, keys)
        lowered = [jax.jit(trainer.init).lower(keys), jax.jit(trainer.run_chunk).lower(state),
                   jax.jit(trainer.evaluate).lower(state, keys)]
        return [_dot_precisions(x.as_text()) for x in lowered]
    assert PAPER.agent.matmul_precision == "float32"
    init, run_chunk, evaluate = precisions(PAPER.agent.matmul_precision)
    assert set(init) <= {"HIGHEST"}, init  # (init's forward passes are dead code: often no product is left)
    for program, dots in (("run_chunk", run_chunk), ("evaluate", evaluate)):
        assert dots and set(dots) == {"HIGHEST"}, (program, dots)
    run_chunk_default = precisions("default")[1]
    assert len(run_chunk_default) > 10 and set(run_chunk_default) == {"default"}

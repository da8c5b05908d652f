"""The paper's grid as one program: every variant inside it is its own single-variant program."""

import pathlib
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import pddpg_jax as pj
from helpers import leaves_close, small_config
from pddpg_jax import replay, variants

sys.path.insert(0, str(pathlib.Path(__file__).parents[1] / "experiments"))
import paper  # noqa: E402  (the grid's configs, hyperparameters and keys, as the experiment makes them)


def test_variant_names_and_their_configs():
    assert len(variants.VARIANTS) == 8
    cfg = variants.variant_config(small_config(), "ddpg:ou")
    assert cfg.noise.kind == "ou" and not cfg.replay.prioritized and not cfg.train.variants_as_data
    hp = variants.grid_hyperparams(small_config(), ["ddpg:none", "pddpg:adaptive"], seeds=3)
    np.testing.assert_array_equal(hp.noise_kind, [0, 0, 0, 3, 3, 3])
    np.testing.assert_array_equal(hp.prioritized, [0, 0, 0, 1, 1, 1])
    np.testing.assert_allclose(hp.alpha, [0, 0, 0, 0.6, 0.6, 0.6], rtol=1e-6)
    with pytest.raises(ValueError, match="ddpg:bogus.*valid"):
        variants.variant_config(small_config(), "ddpg:bogus")


# preset=paper, every loop option as the preset sets it (held perturbed copies, sigma adapted on a uniform
# batch, time limits stored as terminal, the std floor, TF initialisers, the blocks sampler, ...), at a toy
# size: 8 envs of `fast` with 4-step episodes, one update of batch 16 per iteration (env step), 16-16 nets,
# and sigma adapted every 4 updates (the preset's 50 would come after the horizon), so that the horizon
# holds episode ends (copies retaken) and adaptations.
TOY = ["env=fast", "env.episode_length=4", "train.num_envs=8", "train.updates_per_iteration=1", "train.batch_size=16",
       "replay.capacity=512", "agent.actor_hidden=[16,16]", "agent.critic_hidden=[16,16]", "train.num_eval_envs=2"]
ADAPT_EVERY = 4
# The horizon: one chunk of this many iterations (= updates). See the test's docstring.
HORIZON = 6


@pytest.fixture(scope="module")
def grid_run():
    """All 8 variants as experiments/paper.py runs them: one program, its configs, hyperparameters and keys
    (seed 0 of every variant: the same key), one chunk from init. Compiled once for the module."""
    names = list(variants.VARIANTS)
    toy = [*TOY, f"train.iterations_per_chunk={HORIZON}", f"train.total_steps={8 * HORIZON}"]
    configs = {v: (cfg.replace(noise={"adapt_every": ADAPT_EVERY}), resolved)
               for v, (cfg, resolved) in paper.variant_configs(toy, names, seeds=1).items()}
    hp, init_keys, _ = paper.program_inputs(configs, range(1))
    grid = pj.make_trainer(paper.one_program(configs))
    starts = jax.jit(jax.vmap(grid.init))(init_keys, hp)
    states, metrics = jax.jit(jax.vmap(grid.run_chunk))(starts)
    return names, configs, init_keys, starts, states, metrics


def test_the_grid_runs_the_papers_loop_and_pairs_its_seeds(grid_run):
    names, configs, init_keys, starts, _, _ = grid_run
    cfg = configs[names[0]][0]
    # The preset's loop options reach the toy config (TOY overrides none of them).
    assert cfg.noise.perturbed_copy and cfg.noise.adapt_batch == "uniform" and not cfg.agent.bootstrap_time_limits
    assert (cfg.agent.initializers, cfg.replay.method, cfg.train.learning_starts) == ("tf", "blocks", 0)
    for name in names:  # a variant's config is variants.variant_config of any other's
        assert variants.variant_config(cfg, name) == configs[name][0], name
    # Seed k has one key in every variant, so it starts alike in all 8: the same initial networks and env states.
    np.testing.assert_array_equal(jax.random.key_data(init_keys), np.broadcast_to(jax.random.key_data(init_keys[0]),
                                                                                 init_keys.shape))
    for part in (starts.agent.actor, starts.agent.critic, starts.env_state.obs):
        for leaf in jax.tree.leaves(part):
            np.testing.assert_array_equal(leaf, np.broadcast_to(leaf[0], leaf.shape))


@pytest.mark.parametrize("name", variants.VARIANTS)
def test_every_variant_in_the_grid_program_is_its_own_program(grid_run, name):
    """Run i of the grid program equals variant i's own lean program (variants.variant_config: the program
    `python -m pddpg_jax.run algo=.. noise=..` compiles) from the same key, to rtol 1e-5, after HORIZON = 6
    updates (6 env steps per env: each env's first episode ends at step 4 and its held copy is retaken; sigma
    adapted once, at update 4). Why 6: the two programs round differently (ddpg:none alone is bit for bit),
    and with PER a rounding difference can become another draw (priorities steer it), after which the runs
    part. Measured on a CPU, as the largest |grid - own| / (1e-6 + 1e-5 |own|) over the networks, optimiser states, buffer and
    priorities (the share of this tolerance used), after u updates: the DDPG runs stay at most 1.7e-2 up
    to u = 24, pddpg:none 3.4e-2, pddpg:adaptive 3.2e-2; pddpg:gaussian is at 9.4e-3 (u = 4), 5.5e-2 (5, 6),
    0.37 (8), 1.2 (15), pddpg:ou at 1.1e-2 (10), 0.25 (14), 1.4 (17). At 6 the worst run uses 5.5e-2 of it."""
    names, configs, init_keys, _, states, metrics = grid_run
    i = names.index(name)
    single = pj.make_trainer(configs[name][0])
    state, m = jax.jit(lambda k: single.run_chunk(single.init(k)))(init_keys[i])
    assert int(state.updates) == HORIZON
    mine = jax.tree.map(lambda x: x[i], states)
    for part in ("agent", "normalizer", "episode_return", "episodes"):
        leaves_close(getattr(mine, part), getattr(state, part), rtol=1e-5, atol=1e-6)
    leaves_close(mine.env_state.obs, state.env_state.obs, rtol=1e-5, atol=1e-6)
    leaves_close(mine.replay.storage, state.replay.storage, rtol=1e-5, atol=1e-6)
    if configs[name][0].replay.prioritized:
        np.testing.assert_allclose(mine.replay.priorities.leaves, state.replay.priorities.leaves, rtol=1e-5, atol=1e-6)
    for k in m:
        np.testing.assert_allclose(metrics[k][i], m[k], rtol=1e-5, atol=1e-6, err_msg=f"{name} {k}")
    # The grid's other kinds' metrics read NaN for this run.
    for k in set(metrics) - set(m):
        assert np.all(np.isnan(metrics[k][i])), (name, k)


def test_uniform_runs_in_a_mixed_program_draw_iid_with_unit_weights():
    size, batch = 64, 64
    def sample(flag, key):
        buf = replay.either(capacity=size, is_prioritized=flag, alpha=1.0)
        state = buf.add(buf.init({"x": jnp.zeros(())}), {"x": jnp.arange(size, dtype=jnp.float32)})
        # Slot 0 gets almost all the mass: a prioritized draw takes it nearly always.
        state = buf.update(state, jnp.arange(size), jnp.where(jnp.arange(size) == 0, 1e4, 1.0))
        return buf.sample(state, key, batch, 0.4)
    keys = jax.random.split(jax.random.PRNGKey(0), 200)
    flags = jnp.array([True, False])
    (_, slots, weights) = jax.jit(jax.vmap(lambda k: jax.vmap(sample, in_axes=(0, None))(flags, k)))(keys)
    per, uni = np.asarray(slots[:, 0]), np.asarray(slots[:, 1])
    assert (per == 0).mean() > 0.9                       # the prioritized run follows the priorities
    np.testing.assert_array_equal(weights[:, 1], 1.0)    # the uniform run's weights are exactly 1
    assert abs((uni == 0).mean() - 1 / size) < 0.01      # ... and it ignores the priorities
    # i.i.d.: a batch of 64 from 64 slots repeats slots (64 (1 - (63/64)^64) = 40.7 distinct expected);
    # stratified draws would take each slot once.
    distinct = np.mean([len(set(row)) for row in uni])
    assert 37 < distinct < 44, distinct
    # The same slots as the uniform buffer draws from the same key.
    ubuf = replay.uniform(size)
    ustate = ubuf.add(ubuf.init({"x": jnp.zeros(())}), {"x": jnp.arange(size, dtype=jnp.float32)})
    np.testing.assert_array_equal(uni[0], ubuf.sample(ustate, keys[0], batch)[1])

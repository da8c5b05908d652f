"""The paper's grid as one program: every variant inside it is its own single-variant program."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import pddpg_jax as pj
from helpers import leaves_close, small_config
from pddpg_jax import replay, variants

SHORT = dict(total_steps=160, iterations_per_chunk=10)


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


def test_every_variant_in_the_grid_program_is_its_own_program():
    # blocks: the paper preset's sampler (it draws as cumsum does: test_replay.py)
    base = small_config(**SHORT).replace(replay={"method": "blocks"})
    grid = pj.make_trainer(variants.grid_config(base))
    names = list(variants.VARIANTS)
    keys = jax.random.split(jax.random.PRNGKey(4), len(names))
    hp = variants.grid_hyperparams(base, names, seeds=1)
    states, metrics = jax.jit(jax.vmap(grid.train))(keys, hp)
    # Four single programs cover both replays and every noise kind (each compile costs ~10 s on a CPU).
    for name in ("ddpg:none", "ddpg:adaptive", "pddpg:gaussian", "pddpg:ou"):
        i = names.index(name)
        single = pj.make_trainer(variants.variant_config(base, name))
        state, m = jax.jit(single.train)(keys[i])
        assert int(state.updates) > 0
        mine = jax.tree.map(lambda x: x[i], states)
        leaves_close(mine.agent, state.agent, rtol=1e-5, atol=1e-6)
        leaves_close(mine.replay.storage, state.replay.storage, rtol=1e-5, atol=1e-6)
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

"""Tests for pddpg_jax.replay and pddpg_jax.sum_tree (CPU, small capacities)."""

import functools
import pathlib
import sys
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.stats

from pddpg_jax import replay, sum_tree

sys.path.insert(0, str(pathlib.Path(__file__).parents[1] / "experiments"))
import replay_accuracy  # noqa: E402  (the float64 reference of the large-capacity test)

METHODS = ["cumsum", "blocks"]
# The two large statistical tests run the cumsum sampler: blocks draws cumsum's slots but for about a few draws
# in 10^6 (test_blocks_draws_cumsum_slots_but_where_rounding_moves_a_block_edge), and each costs a minute.
STATISTICAL_METHODS = ["cumsum"]
# Test inputs are NumPy arrays: each eager jnp op would compile a small program
# of its own, which is most of the time a CPU test spends.
EXAMPLE = {"obs": np.zeros((3,), np.float32), "reward": np.zeros((), np.float32)}


@functools.cache
def jitted_buffer(kind, capacity=64, alpha=0.6, eps=1e-6):
    """A buffer whose functions are jitted, shared by the tests that use the same
    settings, so that each program compiles once per session, not once per test."""
    if kind == "uniform":
        buf = replay.uniform(capacity)
    else:
        buf = replay.prioritized(capacity, alpha=alpha, eps=eps, method=kind)
    return buf._replace(
        init=jax.jit(buf.init),
        add=jax.jit(buf.add),
        sample=jax.jit(buf.sample, static_argnums=2),
        update=jax.jit(buf.update),
        probabilities=jax.jit(buf.probabilities),
    )


def make_items(start, count):
    """`count` transitions whose reward is their serial number (to find them later)."""
    serial = np.arange(start, start + count, dtype=np.float32)
    return {"obs": np.stack([serial, -serial, 2 * serial], axis=1), "reward": serial}


def raw_leaves(state):
    """Leaf values p ** alpha of every slot, whichever backend holds them."""
    capacity = state.storage["reward"].shape[0]
    if isinstance(state.priorities, replay.BlockLeaves):
        return np.asarray(state.priorities.leaves[:capacity])
    return np.asarray(state.priorities)


def planted(buf, method, values):
    """A full buffer whose leaves are exactly `values` (zeros included, which update never writes)."""
    state = buf.add(buf.init(EXAMPLE), make_items(0, len(values)))
    if method == "blocks":  # its block sums and mins follow the leaves
        index = replay._INDEXES["blocks"](len(values))
        return state.replace(priorities=index.write(index.init(), np.arange(len(values)), values))
    return state.replace(priorities=values)


def filled_state(buf, count, seed=0, td_scale=3.0):
    """A buffer holding `count` items whose priorities come from random TD errors."""
    state = buf.add(buf.init(EXAMPLE), make_items(0, count))
    td = (td_scale * np.random.default_rng(seed).standard_normal(count)).astype(np.float32)
    return buf.update(state, np.arange(count), td), td.astype(np.float64)


def reference_probabilities(td, alpha, eps, capacity):
    leaves = (np.abs(td) + eps) ** alpha
    probs = np.zeros(capacity)
    probs[: len(td)] = leaves / leaves.sum()
    return probs


@functools.cache
def _drawer(buf, num_batches, batch_size):
    def draw(state, seed, beta):
        keys = jax.random.split(jax.random.key(seed), num_batches)
        return jax.vmap(lambda k: buf.sample(state, k, batch_size, beta))(keys)

    return jax.jit(draw)


def draw_many(buf, state, num_batches, batch_size, beta=0.4, seed=1):
    """`num_batches` independent sample calls on the same state, in one program."""
    return _drawer(buf, num_batches, batch_size)(state, seed, np.float32(beta))


# ----------------------------------------------------------------------------
# Sampling distribution and weights


@pytest.mark.parametrize("method", METHODS)
def test_sampling_matches_probabilities_chi_square(method):
    capacity, stored, alpha, eps = 64, 50, 0.6, 1e-6
    buf = jitted_buffer(method, capacity, alpha, eps)
    state, td = filled_state(buf, stored)
    _, indices, _ = draw_many(buf, state, num_batches=1600, batch_size=64)  # 102_400 draws
    counts = np.bincount(np.asarray(indices).ravel(), minlength=capacity)
    assert counts[stored:].sum() == 0, "drew an empty slot"

    expected_p = reference_probabilities(td, alpha, eps, capacity)[:stored]
    expected = expected_p * counts.sum()
    assert expected.min() > 5  # chi-square is valid
    assert scipy.stats.chisquare(counts[:stored], expected).pvalue > 1e-3
    # The test has power: the same counts clearly reject uniform sampling.
    uniform_expected = np.full(stored, counts.sum() / stored)
    assert scipy.stats.chisquare(counts[:stored], uniform_expected).pvalue < 1e-3


@pytest.mark.parametrize("method", STATISTICAL_METHODS)
def test_sampling_at_2_20_slots_matches_exact_float64_procedure(method):
    # 2**20 slots full of exponentially distributed |TD| (leaves (|td| + eps) ** 0.6), 40 * 2**20
    # draws through the public API (163,840 calls of batch 256, vmapped, in one program), compared
    # with the stratified procedure done exactly in float64 on the same stored leaves. A sampler
    # that compares float32 targets with float32 prefix sums over the whole buffer quantises every
    # slot's boundaries to the float32 spacing near the total (~0.06 at a total of ~1e6, a sizeable
    # part of one leaf's mass): it gave z = +43 (cumsum) and +42 (tree), and left 4,270 and 4,117
    # slots never drawn where the exact procedure leaves 2,792 +- 44.
    capacity, batch_size, calls = 2**20, 256, 163_840
    buf = replay.prioritized(capacity, alpha=replay_accuracy.ALPHA, eps=replay_accuracy.EPS, method=method)
    got = replay_accuracy.measure(buf, capacity, batch_size, calls)
    assert got["draws"] == calls * batch_size and got["zero_leaf_draws"] == 0
    # The chi-square z of the exact procedure has mean exact_z (-0.18 here: stratification makes
    # counts a little less variable than multinomial ones) and a spread of about 1 (NumPy
    # simulations of the exact procedure, float64, same leaves: z = +0.08, +0.49). A bound of 5
    # is a 5-sigma margin for the exact sampler and still 8x below the quantised samplers' +42.
    assert abs(got["z"] - got["exact_z"]) < 5, got
    # Never-drawn slots (the smallest leaves): expected 2,792, sd 44 for the exact procedure
    # (simulated: 2,869 and 2,815); the quantised samplers were 30 sd above it.
    assert abs(got["never_drawn"] - got["exact_never_drawn"]) < 5 * got["exact_never_drawn_sd"], got


@pytest.mark.parametrize("method", STATISTICAL_METHODS)
def test_non_power_of_two_partly_filled_matches_exact_procedure(method):
    # 3000 slots (blocks of 64, the last padded with 8 zero leaves), 2345 stored: the stored
    # part ends inside a block and the last 10 blocks are empty. Batch 16, well below the 37
    # stored blocks, so the exact (one-level) procedure's expectations apply.
    capacity, stored, batch_size, calls = 3000, 2345, 16, 25_600
    buf = replay.prioritized(capacity, alpha=replay_accuracy.ALPHA, eps=replay_accuracy.EPS, method=method)
    state = replay_accuracy.filled_state(buf, replay_accuracy.exponential_td(stored, seed=3))
    leaves = replay_accuracy.stored_leaves(state, capacity)
    assert np.all(leaves[:stored] > 0) and np.all(leaves[stored:] == 0)
    counts = replay_accuracy.count_draws(buf, state, 4, batch_size, calls)
    assert counts.sum() == batch_size * calls and counts[stored:].sum() == 0
    exact = replay_accuracy.exact_expectations(leaves, batch_size, calls)
    # Same bound and reasoning as at 2**20 (z has a spread of about 1 under the exact procedure).
    assert abs(replay_accuracy.chi_square_z(counts, leaves) - exact["z"]) < 5
    never = np.sum(counts[:stored] == 0)
    assert abs(never - exact["never_drawn"]) < 5 * exact["never_drawn_sd"] + 1


@pytest.mark.parametrize("method", METHODS)
def test_capacity_one(method):
    buf = jitted_buffer(method, 1)
    state = buf.add(buf.init(EXAMPLE), make_items(7, 1))
    state = buf.update(state, np.array([0]), np.array([2.5], np.float32))
    batch, indices, weights = buf.sample(state, jax.random.key(0), 1, np.float32(0.5))
    assert int(indices[0]) == 0 and float(weights[0]) == 1.0 and float(batch["reward"][0]) == 7.0
    np.testing.assert_array_equal(buf.probabilities(state), [1.0])
    state = buf.add(state, make_items(8, 1))  # overwrites the only slot
    _, indices, weights = draw_many(buf, state, num_batches=4, batch_size=1)
    assert np.all(np.asarray(indices) == 0) and np.all(np.asarray(weights) == 1.0)


def test_uniform_sampling_chi_square():
    capacity, stored = 64, 40
    buf = jitted_buffer("uniform", capacity)
    state = buf.add(buf.init(EXAMPLE), make_items(0, stored))
    batch, indices, weights = draw_many(buf, state, num_batches=1600, batch_size=64)
    counts = np.bincount(np.asarray(indices).ravel(), minlength=capacity)
    assert counts[stored:].sum() == 0
    assert scipy.stats.chisquare(counts[:stored]).pvalue > 1e-3
    assert np.all(np.asarray(weights) == 1.0)
    np.testing.assert_array_equal(batch["reward"], indices.astype(np.float32))


@pytest.mark.parametrize("method", METHODS)
def test_probabilities_and_weights_match_float64_reference(method):
    capacity, stored, alpha, eps, beta = 64, 20, 0.6, 1e-6, 0.45
    buf = jitted_buffer(method, capacity, alpha, eps)
    state, td = filled_state(buf, stored, seed=3)

    probs = reference_probabilities(td, alpha, eps, capacity)
    np.testing.assert_allclose(buf.probabilities(state), probs, rtol=2e-6, atol=0)

    # beta traced: passed through jit as an argument.
    batch, indices, weights = buf.sample(state, jax.random.key(7), 16, np.float32(beta))
    indices = np.asarray(indices)
    n = stored
    w_all = (n * probs[:stored]) ** (-beta)
    expected = w_all[indices] / w_all.max()  # max over stored = (N * P_min) ** -beta
    np.testing.assert_allclose(weights, expected, rtol=2e-6)
    np.testing.assert_array_equal(batch["reward"], indices.astype(np.float32))
    np.testing.assert_array_equal(batch["obs"][:, 1], -indices.astype(np.float32))


@pytest.mark.parametrize("method", METHODS)
def test_batch_normalised_weights_are_over_the_batchs_largest(method):
    """weights_max="batch": (N P_i)^-beta over the batch's largest, so each batch's largest weight is 1; and a
    stored item of near-zero priority that no batch draws (the buffer's p_min) shrinks every "buffer" weight
    but no "batch" one: the difference between deepq's PER and the batch-normalised kind."""
    capacity, stored, beta = 64, 20, 0.7
    buf = replay.prioritized(capacity, alpha=0.6, eps=1e-6, method=method, weights_max="batch")
    state, td = filled_state(buf, stored, seed=3)
    probs = reference_probabilities(td, 0.6, 1e-6, capacity)
    _, indices, weights = jax.jit(buf.sample, static_argnums=2)(state, jax.random.key(7), 16, np.float32(beta))
    w = (stored * probs[np.asarray(indices)]) ** (-beta)
    np.testing.assert_allclose(weights, w / w.max(), rtol=2e-6)
    assert np.max(weights) == 1.0

    buffer_wide = replay.prioritized(capacity, alpha=0.6, eps=1e-6, method=method)
    tiny = lambda b: b.update(filled_state(b, stored, seed=3)[0], np.array([0]), np.array([0.0]))  # slot 0: |TD| 0
    for b, lowest in ((buffer_wide, 1e-2), (buf, 0.2)):
        _, slots, weights = draw_many(b, tiny(b), num_batches=20, batch_size=8, beta=1.0)
        weights = np.asarray(weights)[np.asarray(slots) != 0]
        assert (weights.max() < lowest) == (b is buffer_wide), (lowest, weights.max())


@pytest.mark.parametrize("method", METHODS)
def test_weight_is_one_for_min_priority_item(method):
    # Every slot sampled: the weight of the smallest-priority slot must be exactly 1.
    buf = jitted_buffer(method, 8)
    state = buf.add(buf.init(EXAMPLE), make_items(0, 8))
    state = buf.update(state, np.arange(8), np.array([3.0, 1, 4, 1, 5, 9, 2, 6]) * 1e-3)
    _, indices, weights = draw_many(buf, state, num_batches=50, batch_size=8, beta=1.0)
    indices, weights = np.asarray(indices).ravel(), np.asarray(weights).ravel()
    assert set(indices) == set(range(8))
    assert np.all(weights[(indices == 1) | (indices == 3)] == 1.0)
    assert np.all(weights <= 1.0)


# ----------------------------------------------------------------------------
# Max priority for new items


@pytest.mark.parametrize("method", METHODS)
def test_new_items_get_exact_running_max_priority(method):
    buf = jitted_buffer(method)
    state = buf.add(buf.init(EXAMPLE), make_items(0, 4))
    assert np.all(raw_leaves(state)[:4] == 1.0)  # initial max priority is 1

    update = buf.update
    td = np.array([0.3, 7.77, 2.5, 0.01], np.float32)
    state = update(state, np.arange(4), td)
    max_written = raw_leaves(state)[:4].max()
    assert max_written > 1.0
    # The running max is kept in leaf (p ** alpha) space, bit for bit.
    assert np.asarray(state.max_priority).view(np.uint32) == max_written.view(np.uint32)

    # Lower priorities later do not lower the max.
    state = update(state, np.arange(4), np.full((4,), 1e-3))
    state = buf.add(state, make_items(4, 3))
    new = raw_leaves(state)[4:7]
    np.testing.assert_array_equal(new.view(np.uint32), np.full(3, max_written).view(np.uint32))


# ----------------------------------------------------------------------------
# Ring storage


@pytest.mark.parametrize("kind", METHODS + ["uniform"])
def test_ring_overwrites_oldest_in_order(kind):
    buf = jitted_buffer(kind, 8)
    add = buf.add
    state = add(buf.init(EXAMPLE), make_items(0, 5))
    assert int(state.size) == 5 and int(state.insert_pos) == 5
    state = add(state, make_items(5, 6))  # wraps: slots 5, 6, 7, 0, 1, 2
    expected = np.array([8, 9, 10, 3, 4, 5, 6, 7], np.float32)
    np.testing.assert_array_equal(state.storage["reward"], expected)
    np.testing.assert_array_equal(state.storage["obs"][:, 2], 2 * expected)
    assert int(state.size) == 8 and int(state.insert_pos) == 3
    state = add(state, make_items(11, 8))  # a full capacity at once, from slot 3
    np.testing.assert_array_equal(
        state.storage["reward"], np.array([16, 17, 18, 11, 12, 13, 14, 15], np.float32)
    )
    assert int(state.size) == 8 and int(state.insert_pos) == 3
    np.testing.assert_allclose(buf.probabilities(state), np.full(8, 1 / 8))


@pytest.mark.parametrize("method", METHODS)
def test_overwritten_slot_gets_max_priority_not_its_old_one(method):
    buf = jitted_buffer(method, 8)
    state = buf.add(buf.init(EXAMPLE), make_items(0, 8))
    state = buf.update(state, np.arange(8), np.array([0.1, 5.0, 0.2, 0.3, 1, 1, 1, 1]))
    state = buf.add(state, make_items(8, 1))  # overwrites slot 0
    leaves = raw_leaves(state)
    assert leaves[0] == leaves[1] == np.asarray(state.max_priority)


# ----------------------------------------------------------------------------
# Priority writes


@pytest.mark.parametrize("method", METHODS)
def test_duplicate_indices_in_one_update_are_harmless(method):
    buf = jitted_buffer(method, 8, alpha=1.0)
    state = buf.add(buf.init(EXAMPLE), make_items(0, 6))
    indices = np.array([3, 3, 3, 5, 5, 0])
    td = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    state = buf.update(state, indices, td)
    leaves = raw_leaves(state)
    assert leaves[3] in np.float32([1.0, 2.0, 3.0]) + np.float32(1e-6)
    assert leaves[5] in np.float32([4.0, 5.0]) + np.float32(1e-6)
    np.testing.assert_allclose(buf.probabilities(state).sum(), 1.0, rtol=1e-6)


@pytest.mark.parametrize("method", METHODS)
def test_whole_empty_blocks_and_padding_never_sampled(method):
    # 1000 slots: blocks of 32 (sum_tree.block_size), the last one padded with 24 zero leaves;
    # every other block empty, the rest a mix of zero, huge and tiny leaves.
    capacity = 1000
    block = sum_tree.block_size(capacity)
    assert block == 32
    rng = np.random.default_rng(2)
    values = np.where(rng.random(capacity) < 0.5, 0.0, 10.0 ** rng.uniform(-30, 12, capacity))
    values[(np.arange(capacity) // block) % 2 == 1] = 0.0
    values[-1] = 0.0
    values = values.astype(np.float32)
    buf = jitted_buffer(method, capacity)
    state = planted(buf, method, values)
    _, indices, weights = draw_many(buf, state, num_batches=64, batch_size=256)
    assert np.all(values[np.asarray(indices)] > 0)
    assert np.all(np.isfinite(weights))


@pytest.mark.parametrize("method", METHODS)
def test_zero_priority_and_empty_slots_never_sampled(method):
    capacity = 64
    buf = jitted_buffer(method, capacity)
    # Partially filled: only the first 3 slots may come out.
    state = buf.add(buf.init(EXAMPLE), make_items(0, 3))
    _, indices, _ = draw_many(buf, state, num_batches=256, batch_size=64)
    assert np.asarray(indices).max() < 3

    # Stored slots whose leaf is exactly 0 (not reachable through update, since
    # eps > 0, so planted by hand), mixed with huge and tiny leaves so that
    # float32 rounding is at its worst.
    rng = np.random.default_rng(1)
    values = np.where(rng.random(capacity) < 0.6, 0.0, 10.0 ** rng.uniform(-30, 12, capacity))
    values[-1] = 0.0  # the last segment's draw must not run past the end
    values = np.asarray(values, np.float32)
    state = planted(buf, method, values)
    _, indices, weights = draw_many(buf, state, num_batches=256, batch_size=64)
    assert np.all(np.asarray(values)[np.asarray(indices)] > 0)
    assert np.all(np.isfinite(weights))


@pytest.mark.parametrize("method", METHODS)
def test_unrolled_levels_compute_the_same_bits_as_rolled(method, monkeypatch):
    # CPU runs the per-level loops rolled, accelerators unrolled (sum_tree.rolled_loops):
    # check here that the accelerator form gives the same state and samples.
    def workload():
        buf = replay.prioritized(100, alpha=0.6, method=method)
        state = buf.add(buf.init(EXAMPLE), make_items(0, 70))
        td = jnp.exp(3.0 * jax.random.normal(jax.random.key(2), (70,)))
        state = buf.update(state, np.arange(70), td)
        batch, indices, weights = buf.sample(state, jax.random.key(3), 64, 0.5)
        state = buf.update(state, indices, np.linspace(0.0, 5.0, 64))
        return state, batch, indices, weights

    rolled = jax.jit(workload)()
    monkeypatch.setattr(sum_tree, "rolled_loops", lambda: False)
    unrolled = jax.jit(workload)()
    jax.tree.map(np.testing.assert_array_equal, rolled, unrolled)


# ----------------------------------------------------------------------------
# alpha = 0, vmap, retracing


@pytest.mark.parametrize("method", METHODS)
def test_alpha_zero_is_exactly_uniform(method):
    capacity, stored = 64, 21
    buf = jitted_buffer(method, capacity, alpha=0.0)
    uni = jitted_buffer("uniform", capacity)
    state, _ = filled_state(buf, stored, td_scale=10.0)
    uni_state = uni.add(uni.init(EXAMPLE), make_items(0, stored))
    np.testing.assert_array_equal(buf.probabilities(state), uni.probabilities(uni_state))
    _, indices, weights = draw_many(buf, state, num_batches=20, batch_size=64, beta=0.7)
    assert np.all(np.asarray(weights) == 1.0)
    assert np.asarray(indices).max() < stored


@pytest.mark.parametrize("method", METHODS)
def test_vmap_over_three_buffers_equals_separate_buffers(method):
    buf = replay.prioritized(16, alpha=0.6, method=method)

    def run(state, items, key):
        state = buf.add(state, items)
        _, idx, _ = buf.sample(state, key, 8, 0.5)
        state = buf.update(state, idx, np.arange(8.0) + jax.random.uniform(key, (8,)))
        state = buf.add(state, jax.tree.map(lambda x: x[:5], items))
        batch, idx, w = buf.sample(state, jax.random.fold_in(key, 1), 8, 0.5)
        return state, batch, idx, w, buf.probabilities(state)

    inits = jax.vmap(lambda _: buf.init(EXAMPLE))(np.arange(3))
    items = [make_items(100 * b, 10 + b * 0) for b in range(3)]
    keys = jax.random.split(jax.random.key(4), 3)
    stacked = jax.tree.map(lambda *x: np.stack(x), *items)
    together = jax.jit(jax.vmap(run))(inits, stacked, keys)
    for b in range(3):
        alone = jax.jit(run)(buf.init(EXAMPLE), items[b], keys[b])
        jax.tree.map(
            lambda v, a: np.testing.assert_allclose(v[b], a, rtol=1e-6),
            together,
            alone,
        )


def test_vmap_over_traced_alpha():
    capacity = 16

    def run(alpha):
        buf = replay.prioritized(capacity, alpha=alpha)
        state = buf.add(buf.init(EXAMPLE), make_items(0, 12))
        state = buf.update(state, np.arange(12), jax.random.normal(jax.random.key(5), (12,)))
        _, _, weights = buf.sample(state, jax.random.key(0), 8, 0.9)
        return buf.probabilities(state), weights

    probs, weights = jax.jit(jax.vmap(run))(np.array([0.0, 0.6]))
    assert np.all(np.asarray(weights[0]) == 1.0)
    np.testing.assert_array_equal(probs[0][:12], np.full(12, 1 / 12, np.float32))
    probs_06, weights_06 = jax.jit(lambda: run(0.6))()
    np.testing.assert_allclose(probs[1], probs_06, rtol=1e-6)
    np.testing.assert_allclose(weights[1], weights_06, rtol=1e-6)


@pytest.mark.parametrize("kind", METHODS + ["uniform"])
def test_no_retracing_and_stable_state_types(kind):
    buf = replay.uniform(64) if kind == "uniform" else replay.prioritized(64, method=kind)
    traces = {"add": 0, "sample": 0, "update": 0}

    def counted(name, fn):
        def wrapper(*args):
            traces[name] += 1
            return fn(*args)

        return wrapper

    add = jax.jit(counted("add", buf.add), donate_argnums=0)
    sample = jax.jit(counted("sample", lambda s, k, b: buf.sample(s, k, 16, b)))
    update = jax.jit(counted("update", buf.update), donate_argnums=0)

    def signature(state):
        return jax.tree.map(lambda x: (x.shape, x.dtype, x.weak_type), state)

    state = buf.init(EXAMPLE)
    first = signature(state)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # e.g. "donated buffers were not usable"
        for step in range(5):
            state = add(state, make_items(10 * step, 10))
            _, indices, _ = sample(state, jax.random.key(step), 0.4 + 0.1 * step)
            state = update(state, indices, jnp.linspace(0.0, step, 16))
            assert signature(state) == first
    assert traces == {"add": 1, "sample": 1, "update": 1}
    assert add._cache_size() == sample._cache_size() == update._cache_size() == 1


# ----------------------------------------------------------------------------
# Errors


def _bad_add(kind, transitions, capacity=8):
    buf = replay.uniform(capacity) if kind == "uniform" else replay.prioritized(capacity, method=kind)
    return lambda: buf.add(buf.init(EXAMPLE), transitions)


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: replay.prioritized(0), r"capacity must be an int in \[1, \d+\], got 0"),
        (lambda: replay.prioritized(-3), r"capacity .* got -3"),
        (lambda: replay.prioritized(8.0), r"capacity .* got 8\.0"),
        (lambda: replay.prioritized(True), r"capacity .* got True"),
        (lambda: replay.uniform(0), r"capacity must be an int in \[1, \d+\], got 0"),
        (lambda: replay.prioritized(8, alpha=1.5), r"alpha must be in \[0, 1\], got 1\.5"),
        (lambda: replay.prioritized(8, alpha=-0.1), r"alpha must be in \[0, 1\], got -0\.1"),
        (lambda: replay.prioritized(8, alpha=np.float32(2)), r"alpha must be in \[0, 1\]"),
        (lambda: replay.prioritized(8, eps=0.0), r"eps must be in \(0, inf\), got 0\.0"),
        (lambda: replay.prioritized(8, eps=-1e-6), r"eps must be in \(0, inf\), got -1e-06"),
        (lambda: replay.prioritized(8, method="heap"), r"method must be one of \('cumsum', 'blocks'\), got 'heap'"),
        (lambda: replay.prioritized(8, weights_max="max"), r"weights_max must be one of \('buffer', 'batch'\), got 'max'"),
    ],
)
def test_constructor_errors(make, match):
    with pytest.raises(ValueError, match=match):
        make()


@pytest.mark.parametrize("kind", METHODS + ["uniform"])
@pytest.mark.parametrize(
    "transitions, match",
    [
        ({"obs": np.zeros((2, 3))}, r"pytree structure"),
        ({"obs": np.zeros((2, 4)), "reward": np.zeros((2,))}, r"transitions\['obs'\] must have shape \(n, \*\(3,\)\).*got shape \(2, 4\)"),
        ({"obs": np.zeros((3,)), "reward": np.zeros(())}, r"transitions\['obs'\] must have shape"),
        ({"obs": np.zeros((2, 3), jnp.int32), "reward": np.zeros((2,))}, r"transitions\['obs'\] must have dtype float32, got int32"),
        ({"obs": np.zeros((2, 3)), "reward": np.zeros((3,))}, r"same leading axis .* got lengths \[2, 3\]"),
        ({"obs": np.zeros((9, 3)), "reward": np.zeros((9,))}, r"transitions added at once must be in \[0, capacity=8\], got 9"),
    ],
)
def test_add_errors(kind, transitions, match):
    bad = _bad_add(kind, transitions)
    with pytest.raises(ValueError, match=match):
        bad()
    with pytest.raises(ValueError, match=match):  # found at trace time under jit too
        jax.jit(lambda: bad())()


@pytest.mark.parametrize("kind", METHODS + ["uniform"])
def test_sample_and_update_errors(kind):
    buf = jitted_buffer(kind, 8)  # the checks run at trace time, under jit too
    state = buf.add(buf.init(EXAMPLE), make_items(0, 8))
    key = jax.random.key(0)
    for bad in [0, 9, -1, 4.0]:
        with pytest.raises(ValueError, match=rf"batch_size must be a static int in \[1, capacity=8\], got {bad}"):
            buf.sample(state, key, bad, 0.5)
    with pytest.raises(ValueError, match=r"beta must be in \[0, 1\], got 1\.5"):
        raw = replay.uniform(8) if kind == "uniform" else replay.prioritized(8, method=kind)
        raw.sample(state, key, 4, 1.5)  # checked when concrete (under jit, beta is traced)
    with pytest.raises(ValueError, match=r"indices and td_errors must both have shape \(batch,\), got \(4,\) and \(3,\)"):
        buf.update(state, np.arange(4), np.zeros(3))


def test_init_error_on_empty_example():
    with pytest.raises(ValueError, match="example_transition must contain at least one array"):
        replay.prioritized(8).init({})


def test_blocks_keeps_each_blocks_sum_and_min_equal_to_its_leaves():
    # Many writes, duplicates included: every block's stored sum and min is recomputed from its leaves.
    buf = replay.prioritized(capacity=3000, alpha=0.7, method="blocks")
    state = buf.add(buf.init({"x": jnp.zeros(())}), {"x": jnp.zeros(2500)})
    update = jax.jit(buf.update)
    for i in range(30):
        idx = jax.random.randint(jax.random.PRNGKey(i), (200,), 0, 2500).at[:20].set(7)  # slot 7 twenty times
        state = update(state, idx, jax.random.exponential(jax.random.PRNGKey(100 + i), (200,)))
    prio = state.priorities
    block = prio.leaves.shape[0] // prio.sums.shape[0]
    rows = np.asarray(prio.leaves).reshape(-1, block)
    # (summed inside the jitted update, in another order than here: float32 rounding apart, equal)
    np.testing.assert_allclose(np.asarray(prio.sums), rows.astype(np.float64).sum(axis=1), rtol=1e-6)
    np.testing.assert_array_equal(np.asarray(prio.mins), np.where(rows > 0, rows, np.inf).min(axis=1))


def _blocks_and_cumsum_draws(states, keys, batch_size):
    """(blocks slots, cumsum slots, blocks weights, cumsum weights) of each blocks state in `states` (stacked)
    and of a cumsum state holding the same leaves, for every key in `keys` (steps, calls): one program."""
    capacity = states.storage["x"].shape[1]
    blocks = replay.prioritized(capacity, alpha=replay_accuracy.ALPHA, method="blocks")
    cumsum = replay.prioritized(capacity, alpha=replay_accuracy.ALPHA, method="cumsum")

    def one_state(state):
        cum_state = state.replace(priorities=state.priorities.leaves[:capacity])
        def step(step_keys):  # a step of vmapped calls; lax.map keeps one step's block rows in memory
            _, b, wb = jax.vmap(lambda k: blocks.sample(state, k, batch_size, 0.4))(step_keys)
            _, c, wc = jax.vmap(lambda k: cumsum.sample(cum_state, k, batch_size, 0.4))(step_keys)
            return b, c, wb, wc
        return jax.lax.map(step, keys)
    return jax.jit(jax.vmap(one_state))(states)


def test_blocks_draws_cumsum_slots_but_where_rounding_moves_a_block_edge():
    # The blocks sampler keeps each block's sum as jnp.sum of its leaves; cumsum takes it as the end of the
    # block's prefix sums: the same number summed in another order, so the two blocks' float32 edges differ by
    # a rounding error or two, and a stratified target that falls between them goes to the neighbouring block
    # (at the same fraction of that block's mass). Measured on a CPU at 2**16 slots, batch 64: 6 of 2**20 draws
    # moved on a full buffer of exponential |TD|; on these two buffers 2 of 2**21 (partly filled) and 15 of 2**21
    # (wrapped) with other keys, 1 of these 2**20. Everything else is the same code on the same numbers.
    capacity, batch_size, steps, calls = 2**16, 64, 8, 1024  # 256 blocks of 256; 2**19 draws per buffer
    buf = replay.prioritized(capacity, alpha=replay_accuracy.ALPHA, method="blocks")
    block = sum_tree.block_size(capacity)
    rng = np.random.default_rng(5)
    # |TD| whose scale grows along the buffer, so that blocks differ in mass (the chi-square below has power).
    def td(n):
        return (rng.exponential(1.0, n) * np.linspace(0.5, 4.0, n)).astype(np.float32)
    example = {"x": np.zeros((), np.float32)}
    # Partly filled: 45,000 stored, the last stored block partly and the last 80 blocks not at all.
    partly = buf.update(buf.add(buf.init(example), {"x": np.zeros(45_000, np.float32)}), np.arange(45_000),
                        td(45_000))
    # Wrapped: 100,000 written; the newest items hold the running max, 30,000 random slots updated since.
    wrapped = buf.add(buf.init(example), {"x": np.zeros(capacity, np.float32)})
    wrapped = buf.update(wrapped, np.arange(capacity), td(capacity))
    wrapped = buf.add(wrapped, {"x": np.zeros(100_000 - capacity, np.float32)})
    some = rng.choice(capacity, 30_000, replace=False)
    wrapped = buf.update(wrapped, some, td(30_000))
    states = jax.tree.map(lambda a, b: jnp.stack([a, b]), partly, wrapped)
    keys = jax.random.split(jax.random.PRNGKey(0), steps * calls).reshape(steps, calls, -1)
    b, c, wb, wc = (np.asarray(x).reshape(2, -1) for x in _blocks_and_cumsum_draws(states, keys, batch_size))
    draws = b.size  # 2**20
    moved = b != c
    # Only at a block edge: a draw either takes cumsum's slot or one in the next block up or down.
    assert np.all(np.abs(b[moved] // block - c[moved] // block) == 1), list(zip(b[moved], c[moved]))[:10]
    assert moved.sum() / draws < 1e-4, moved.sum()  # measured 1e-6 to 7e-6 (above)
    np.testing.assert_allclose(wb[~moved], wc[~moved], rtol=1e-6)  # the same slot, the same weight
    # The same distribution: each buffer's draws per block against the blocks' float64 share of the mass.
    # (Stratified over blocks, the counts vary less than multinomial ones: the test errs toward passing, and
    # the agreement above with cumsum, whose distribution the float64 tests check, carries the rest.)
    for name, state, slots in (("partly", partly, b[0]), ("wrapped", wrapped, b[1])):
        leaves = replay_accuracy.stored_leaves(state, capacity)
        mass = np.pad(leaves, (0, -capacity % block)).reshape(-1, block).sum(axis=1)
        stored = mass > 0
        counts = np.bincount(slots // block, minlength=len(mass))
        assert counts[~stored].sum() == 0, name
        expected = mass[stored] / mass.sum() * slots.size
        assert scipy.stats.chisquare(counts[stored], expected).pvalue > 1e-3, name
        # ... with power: the same counts reject drawing every stored block alike.
        assert scipy.stats.chisquare(counts[stored]).pvalue < 1e-6, name

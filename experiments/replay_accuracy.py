"""How closely the prioritized sampler follows its exact distribution at real capacities.

Fills a buffer of ``capacity`` slots through the public API with exponentially distributed |TD|
errors (leaves ``(|td| + eps) ** alpha``), draws many stratified batches through ``buf.sample``,
and compares the per-slot counts with the exact procedure done in float64 on the same stored
leaves: the total cut into ``batch_size`` equal segments, one uniform target in each, the slot
whose prefix-sum interval holds it. Two numbers:

- the chi-square z of the counts against the exact probabilities ``leaf_i / sum(leaves)``:
  ``(chi2 - df) / sqrt(2 df)`` over the positive slots, ``df`` = their number - 1. Stratification
  makes counts less variable than multinomial ones, so even the exact procedure gives a z below
  0; :func:`exact_expectations` computes its expected value (not a simulation: each target is
  uniform in its own segment, so a slot's count per call is a sum of independent Bernoullis, one
  per segment its interval overlaps, with the overlaps as probabilities);
- the number of positive slots never drawn, against the exact procedure's expectation (same
  computation).

The buffer's two-level sampler keeps the stratification at the level of blocks only (a block is
chosen by a stratified target, its slot by a fresh uniform draw within it), so its counts follow
the exact procedure's closely when a batch is small against the number of blocks (batch 256 at
2^20 slots: 1024 blocks), and are more variable than them at larger batches, with the same
marginal probabilities; :func:`two_level_expectations` gives its expectations, for comparison.

Used by tests/test_replay.py (2^20 slots) and by ``experiments/bench_replay.py --accuracy``.
"""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

ALPHA, EPS = 0.6, 1e-6


def exponential_td(capacity: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).exponential(1.0, capacity).astype(np.float32)


@functools.cache
def _filler(buf):
    example = {"reward": np.zeros((), np.float32)}

    def fill(td):
        count = td.shape[0]
        state = buf.init(example)
        state = buf.add(state, {"reward": jnp.arange(count, dtype=jnp.float32)})
        return buf.update(state, jnp.arange(count), td)

    return jax.jit(fill)


def filled_state(buf, td: np.ndarray):
    """A buffer holding ``len(td)`` items whose priorities come from ``td`` (public API only)."""
    return _filler(buf)(td)


def stored_leaves(state, capacity: int) -> np.ndarray:
    """The stored leaves (``p ** alpha``, 0 on empty slots) as float64, whichever backend."""
    priorities = state.priorities
    if hasattr(priorities, "leaves"):  # replay.BlockLeaves: padded to whole blocks (its .sums are the blocks')
        return np.asarray(priorities.leaves[:capacity], np.float64)
    return np.asarray(priorities, np.float64)


@functools.cache
def _counter(buf, batch_size: int, calls_per_step: int, steps: int):
    def count(state, key):
        def step(i, counts):
            keys = jax.random.split(jax.random.fold_in(key, i), calls_per_step)
            _, indices, _ = jax.vmap(lambda k: buf.sample(state, k, batch_size, 0.4))(keys)
            return counts.at[indices.ravel()].add(1)

        return jax.lax.fori_loop(0, steps, step, jnp.zeros((buf.capacity,), jnp.int32))

    return jax.jit(count)


def count_draws(buf, state, seed: int, batch_size: int, calls: int, calls_per_step: int = 4096):
    """Per-slot counts of ``calls`` independent ``buf.sample`` calls of ``batch_size`` each.

    One jitted program: a ``fori_loop`` over steps of vmapped calls, as many per step as the
    largest divisor of ``calls`` that is a power of two <= ``calls_per_step``.
    """
    calls_per_step = math.gcd(calls, 1 << (calls_per_step.bit_length() - 1))
    counter = _counter(buf, batch_size, calls_per_step, calls // calls_per_step)
    return np.asarray(counter(state, jax.random.key(seed)))


def chi_square_z(counts: np.ndarray, leaves: np.ndarray) -> float:
    """``(chi2 - df) / sqrt(2 df)`` of ``counts`` against probabilities ``leaves / sum``, over
    the positive leaves (``df`` = their number - 1). Draws of zero leaves are not counted here:
    check ``counts[leaves == 0]`` separately."""
    positive = leaves > 0
    expected = counts[positive].sum() * leaves[positive] / leaves[positive].sum()
    chi2 = np.sum((counts[positive] - expected) ** 2 / expected)
    df = positive.sum() - 1
    return float((chi2 - df) / np.sqrt(2 * df))


def _segment_pieces(lo: np.ndarray, hi: np.ndarray):
    """Split intervals ``[lo, hi)`` (in segment units) into their parts in each unit segment:
    (first part, last part, number of whole segments between); one part only if they share one."""
    first_segment, last_segment = np.floor(lo), np.floor(hi)
    single = first_segment == last_segment
    first = np.where(single, hi - lo, first_segment + 1 - lo)
    last = np.where(single, 0.0, hi - last_segment)
    whole = np.where(single, 0.0, np.maximum(last_segment - first_segment - 1, 0.0))
    return first, last, whole


def _z_of_expected_chi2(variance, mean, positive) -> float:
    # E[(c - e)^2 / e] = Var(c) / e for each slot; per call, so the number of calls cancels.
    df = positive.sum() - 1
    return float((np.sum(variance[positive] / mean[positive]) - df) / np.sqrt(2 * df))


def exact_expectations(leaves: np.ndarray, batch_size: int, calls: int) -> dict:
    """Expected chi-square z and never-drawn count of the exact stratified procedure (float64).

    In one call, slot i's interval ``[c_{i-1}, c_i)`` (prefix sums in units of one segment,
    ``total / batch_size``) overlaps segments j by lengths o_ij; target j lands in it with
    probability o_ij, independently of the other targets. So its count has variance
    ``sum_j o_ij (1 - o_ij)`` (only the two partial segments at its ends contribute) and it is
    missed with probability ``prod_j (1 - o_ij)`` (0 if it covers a whole segment).
    """
    leaves = np.asarray(leaves, np.float64)
    positive = leaves > 0
    bounds = np.concatenate([[0.0], np.cumsum(leaves)]) * (batch_size / leaves.sum())
    first, last, whole = _segment_pieces(bounds[:-1], bounds[1:])
    mean = bounds[1:] - bounds[:-1]
    variance = first * (1 - first) + last * (1 - last)
    missed = ((1 - first) * (1 - last) * (whole == 0))[positive] ** calls
    return {
        "z": _z_of_expected_chi2(variance, mean, positive),
        "never_drawn": float(missed.sum()),
        "never_drawn_sd": float(np.sqrt(np.sum(missed * (1 - missed)))),
    }


def two_level_expectations(leaves: np.ndarray, batch_size: int, calls: int, block: int) -> dict:
    """The same for the exact two-level procedure: a block of ``block`` leaves chosen by the
    stratified targets, then slot i in it with probability ``leaf_i / block_sum``, afresh.

    Target j picks slot i with probability ``r_jb * pi_i`` (``r_jb``: the part of segment j in
    slot i's block b, ``pi_i = leaf_i / block_sum``), independently over j.
    """
    leaves = np.asarray(leaves, np.float64)
    padded = np.concatenate([leaves, np.zeros((-len(leaves)) % block)])
    block_sums = padded.reshape(-1, block).sum(axis=1)
    bounds = np.concatenate([[0.0], np.cumsum(block_sums)]) * (batch_size / block_sums.sum())
    first, last, whole = (np.repeat(x, block) for x in _segment_pieces(bounds[:-1], bounds[1:]))
    span = np.repeat(bounds[1:] - bounds[:-1], block)
    sums = np.repeat(block_sums, block)
    share = np.where(sums > 0, padded / np.where(sums > 0, sums, 1.0), 0.0)
    positive = padded > 0
    variance = share * span - share**2 * (first**2 + last**2 + whole)
    missed = ((1 - first * share) * (1 - last * share) * (1 - share) ** whole)[positive] ** calls
    return {
        "z": _z_of_expected_chi2(variance, share * span, positive),
        "never_drawn": float(missed.sum()),
        "never_drawn_sd": float(np.sqrt(np.sum(missed * (1 - missed)))),
    }


def simulate_exact(leaves: np.ndarray, batch_size: int, calls: int, seed: int = 0) -> np.ndarray:
    """Per-slot counts of the exact stratified procedure, simulated in float64 NumPy (slow-ish:
    to check :func:`exact_expectations`, not needed by the test)."""
    leaves = np.asarray(leaves, np.float64)
    prefix = np.cumsum(leaves)
    total = prefix[-1]
    rng = np.random.default_rng(seed)
    counts = np.zeros(len(leaves), np.int64)
    chunk = max(1, (1 << 22) // batch_size)
    for start in range(0, calls, chunk):
        n = min(chunk, calls - start)
        targets = (np.arange(batch_size) + rng.random((n, batch_size))) * (total / batch_size)
        slots = np.searchsorted(prefix, targets.ravel(), side="right")
        counts += np.bincount(slots, minlength=len(leaves))
    return counts


def measure(buf, capacity: int, batch_size: int, calls: int, seed: int = 0, block: int | None = None) -> dict:
    """Fill a buffer (exponential |TD|), draw ``calls * batch_size`` samples, compare with exact.

    With ``block`` (the sampler's block size), also the exact two-level procedure's expectations.
    """
    state = filled_state(buf, exponential_td(capacity, seed))
    leaves = stored_leaves(state, capacity)
    counts = count_draws(buf, state, seed + 1, batch_size, calls)
    expected = exact_expectations(leaves, batch_size, calls)
    result = {
        "draws": int(counts.sum()),
        "z": chi_square_z(counts, leaves),
        "never_drawn": int(np.sum((counts == 0) & (leaves > 0))),
        "zero_leaf_draws": int(counts[leaves == 0].sum()),
        "exact_z": expected["z"],
        "exact_never_drawn": expected["never_drawn"],
        "exact_never_drawn_sd": expected["never_drawn_sd"],
    }
    if block is not None:
        two_level = two_level_expectations(leaves, batch_size, calls, block)
        result["two_level_z"] = two_level["z"]
        result["two_level_never_drawn"] = two_level["never_drawn"]
    return result

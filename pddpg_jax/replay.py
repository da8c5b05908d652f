"""Replay buffers as pure functions over a pytree state.

Two buffers share one interface, :class:`ReplayBuffer` (a NamedTuple of pure
functions, in the style of Optax and Flashbax)::

    buf = replay.prioritized(capacity=1_000_000, alpha=0.6, eps=1e-6)  # method="cumsum" (default) or "blocks"
    state = buf.init(example_transition)      # one transition, no leading axis
    state = buf.add(state, transitions)       # leading axis = number of new items
    batch, indices, weights = buf.sample(state, key, batch_size, beta)
    state = buf.update(state, indices, td_errors)
    probs = buf.probabilities(state)          # (capacity,), 0 on empty slots

    uni = replay.uniform(capacity=1_000_000)  # same interface, no prioritization

Nothing is jitted here: jit at the call site (``jax.jit(buf.add,
donate_argnums=0)``, or inside one big ``lax.scan``). ``batch_size`` is static;
``beta`` and the constructor's ``alpha`` and ``eps`` may be traced, so a sweep
over them is one compiled program (``jax.vmap`` over a function that builds the
buffer). Every function also vmaps over a leading axis of independent states.

Storage is a ring: slots fill in order, then the oldest item is overwritten.
``state.storage`` is the pytree of arrays with leading axis ``capacity`` and
``state.size`` (int32) the number of stored items, which are always the slots
``[0, size)``. Without a ``stride`` every slot holds its transition whole. With
``stride=S`` (the trainer's: ``num_envs``) each add continues the streams of
the transitions S slots earlier, so a transition's next_obs is the obs of the
one S slots later: ``state.storage`` then has no "next_obs", and
``state.next_obs`` (:mod:`pddpg_jax.obs_once`) keeps the few that differ (the
true final obs where an episode ended) and the newest S. ``add`` takes and
``sample`` gives transitions with "next_obs" either way, the same bits; slots,
priorities and weights do not depend on the layout.

Prioritized replay (Schaul et al., 2016, proportional variant):

- priority ``p = |td| + eps``; a slot's *leaf* is ``p ** alpha``;
- ``P(i) = leaf_i / sum_k leaf_k`` over stored items;
- new items get the largest leaf ever written (1.0 before any update), kept as
  ``state.max_priority`` in leaf (``p ** alpha``) space, so a new item's leaf
  equals that value bit for bit;
- sampling goes in two levels, so that no float32 number compared on the way
  spans the whole total: the slots are cut into blocks of ``B`` consecutive
  slots (``sum_tree.block_size``, a power of two near ``sqrt(capacity)``: 2**10
  at 2**20 slots, 2**11 at 2**22; the last block padded with zero leaves), the
  total mass into ``batch_size`` equal segments; one uniform target in each
  segment chooses the block holding it, by the blocks' sums, then a fresh
  uniform draw times that block's sum chooses the slot within the block, by the
  prefix sums inside it. Each draw is slot i with probability ``P(i)``; a batch
  is stratified over blocks, not over slots within a block, which is the same
  thing while ``batch_size`` is small against the number of blocks (256 against
  1024 at 2**20 slots) and leaves per-slot counts a little more variable than
  stratifying over slots would at larger batches;
- precision: a block boundary is resolved to the float32 spacing near the
  total (2**-24 to 2**-23 of it), i.e. to about ``(capacity / B) * 2**-23`` of a
  mean block's mass (1e-4 at 2**20 slots), and a slot boundary to about 2**-23
  of its block's sum (the fresh draw is a float32 uniform), i.e. to about
  ``B * 2**-23`` of a mean leaf (1e-4 at 2**20 slots, 2.4e-4 at 2**22). Only a
  leaf that small against the mean leaf has its probability visibly quantised
  (with eps = 1e-6, alpha = 0.6 and |TD| ~ 1 the smallest leaves are ~2.5e-4);
- measured on CPU (tests/test_replay.py, experiments/replay_accuracy.py), with
  full buffers of exponentially distributed |TD| and 40 draws per slot in
  batches of 256, against the exact stratified procedure done in float64 on the
  same leaves: at 2**20 slots the per-slot counts' chi-square z is +0.91
  (cumsum) and +0.93 (tree), where the exact procedure expects -0.18 with a
  spread of ~1, and 2,818 and 2,815 slots were never drawn against 2,792 +- 44
  expected; at 2**22 slots z = -0.16 and -0.14 against -0.09, 11,153 and 11,146
  never drawn against 11,063 +- 87. The one-level search this replaced (one
  float32 target against float32 prefix sums over the whole buffer) gave
  z = +43 and 4,270 never drawn at 2**20, z = +1,310 and 92,568 at 2**22 (the figures marked tree are
  those of a sum-tree backend since removed: measured slower than cumsum on an H100,
  experiments/results/replay.md);
- a slot whose leaf is 0 (an empty slot) is never drawn, at either level, however
  float32 rounds;
- IS weights ``w_i = (N P(i)) ** -beta / max_j (N P(j)) ** -beta`` with the max
  over stored items, computed as ``(leaf_i / min_leaf) ** -beta``, which is the
  same number with one rounding step fewer; ``alpha = 0`` gives exactly uniform
  probabilities and weights of exactly 1.

``method="blocks"`` keeps the flat leaves and, beside them, each block's sum and
smallest leaf, recomputed from the block's leaves whenever a write touches it;
sampling reads the block sums and one block of leaves per draw, so its work is
O(capacity / B + batch * B) rather than O(capacity): the backend for small
batches and many vmapped runs (the paper's grid, batch 64). It draws from the
same distribution as cumsum and, from the same leaves and key, the same slot,
except where a target falls within float32 rounding of a block edge: its block
sums are ``jnp.sum`` of the leaves, cumsum's the end of their prefix sums, the
same numbers added in another order, so the two put an edge a rounding error or
two apart and such a draw goes to the neighbouring block instead (at the same
fraction of that block's mass). Measured on CPU at 2**16 slots, partly filled
and wrapped: 1e-6 to 7e-6 of draws (tests/test_replay.py).
``method="cumsum"`` keeps only the flat leaves
and, per sample call, takes prefix sums within each block and over the block
sums, then two binary searches (over blocks, then within the block): O(capacity)
work in a few large, parallel kernels; add and update are a single scatter.
On an H100 (experiments/bench_replay.py, jax 0.11.2) the one-level version of
cumsum was faster than a sum tree for sample+update at every size measured, e.g.
101 vs 182 us at 2**22 slots and batch 256, and ~5x faster to add; so the tree is gone.
"""

from __future__ import annotations

from typing import Any, Callable, NamedTuple

import flax.struct
import jax
import jax.numpy as jnp
import numpy as np

from pddpg_jax import obs_once, sum_tree

# Slot indices are int32; the blocks cover capacity rounded up to a power of two (sum_tree.num_leaves).
MAX_CAPACITY = 2**30
METHODS = ("cumsum", "blocks")
# What the IS weights are normalised by: the largest any stored item could get, from the buffer's smallest
# priority (deepq's PrioritizedReplayBuffer: (p_i / p_min)^-beta), or the batch's own largest (each batch's
# largest weight is 1, as in Dopamine's PER). The first lets one stored item of near-zero |TD| shrink every
# weight, and the TD loss with them, against terms the weights do not scale (a critic L2: docs/paper.md).
WEIGHTS_MAX = ("buffer", "batch")
# With a stride, one kept-apart next_obs per this many slots (obs_once.rows_for) unless told otherwise.
DEFAULT_FINAL_OBS_EVERY = 10

PyTree = Any


class ReplayBuffer(NamedTuple):
    """A replay buffer: pure functions over a state pytree."""

    init: Callable[[PyTree], Any]
    add: Callable[[Any, PyTree], Any]
    sample: Callable[[Any, jax.Array, int, Any], tuple[PyTree, jax.Array, jax.Array]]
    update: Callable[[Any, jax.Array, jax.Array], Any]
    probabilities: Callable[[Any], jax.Array]
    capacity: int


@flax.struct.dataclass
class UniformState:
    storage: PyTree  # arrays with leading axis capacity
    size: jax.Array  # int32 (), number of stored items
    insert_pos: jax.Array  # int32 (), next slot to write (the oldest once full)
    next_obs: Any = None  # obs_once.NextObs with a stride (storage then holds no "next_obs")


@flax.struct.dataclass
class PrioritizedState:
    storage: PyTree  # arrays with leading axis capacity
    size: jax.Array  # int32 (), number of stored items
    insert_pos: jax.Array  # int32 (), next slot to write (the oldest once full)
    priorities: Any  # (capacity,) leaves ("cumsum") or BlockLeaves ("blocks")
    max_priority: jax.Array  # float32 (), largest leaf (p ** alpha) ever written
    next_obs: Any = None  # obs_once.NextObs with a stride (storage then holds no "next_obs")


def lost_final_obs(state: UniformState | PrioritizedState) -> jax.Array:
    """Stored transitions whose kept-apart next_obs was overwritten (obs_once; 0 without a stride)."""
    return jnp.zeros((), jnp.int32) if state.next_obs is None else state.next_obs.lost


# ----------------------------------------------------------------------------
# Argument checks. All of them run at construction or trace time, on static
# values and shapes, so a jitted step pays nothing for them.


def _concrete_float(value) -> float | None:
    """``float(value)`` if it is known now, ``None`` if it is traced."""
    if isinstance(value, jax.core.Tracer):
        return None
    try:
        return float(value)
    except (TypeError, jax.errors.ConcretizationTypeError):
        return None


def _check_capacity(capacity) -> int:
    if (
        isinstance(capacity, bool)
        or not isinstance(capacity, (int, np.integer))
        or not 1 <= capacity <= MAX_CAPACITY
    ):
        raise ValueError(
            f"capacity must be an int in [1, {MAX_CAPACITY}], got {capacity!r}"
        )
    return int(capacity)


def _check_unit_interval(name: str, value) -> None:
    concrete = _concrete_float(value)
    if concrete is not None and not 0.0 <= concrete <= 1.0:  # NaN fails too
        raise ValueError(f"{name} must be in [0, 1], got {value!r}")


def _check_eps(eps) -> None:
    concrete = _concrete_float(eps)
    if concrete is not None and not 0.0 < concrete < np.inf:
        raise ValueError(f"eps must be in (0, inf), got {eps!r}")


def _check_method(method) -> None:
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")


def _check_weights_max(weights_max) -> None:
    if weights_max not in WEIGHTS_MAX:
        raise ValueError(f"weights_max must be one of {WEIGHTS_MAX}, got {weights_max!r}")


def _check_layout(capacity: int, stride, final_rows) -> None:
    """stride None: every slot holds its transition whole (next_obs included). An int in
    [1, capacity]: each add's transitions continue the streams of those ``stride`` slots earlier
    (the trainer's num_envs envs), and next_obs is read from there (obs_once); final_rows (>= 1,
    default ``obs_once.rows_for(capacity, stride, DEFAULT_FINAL_OBS_EVERY)``) next_obs are kept
    apart, where a stream's next obs is not its next transition's obs (episode ends)."""
    for name, value, low, high in (("stride", stride, 1, capacity), ("final_rows", final_rows, 1, MAX_CAPACITY)):
        if value is not None and (isinstance(value, bool) or not isinstance(value, (int, np.integer))
                                  or not low <= value <= high):
            raise ValueError(f"{name} must be None or an int in [{low}, {high}], got {value!r}")
    if final_rows is not None and stride is None:
        raise ValueError(f"final_rows={final_rows!r} needs a stride (without one, every slot holds its next_obs)")


def _check_batch_size(batch_size, capacity: int) -> None:
    if (
        isinstance(batch_size, bool)
        or not isinstance(batch_size, (int, np.integer))
        or not 1 <= batch_size <= capacity
    ):
        raise ValueError(
            f"batch_size must be a static int in [1, capacity={capacity}], "
            f"got {batch_size!r}"
        )


def _shape_and_dtype(leaf) -> tuple[tuple[int, ...], np.dtype]:
    # Works for arrays, tracers, jax.ShapeDtypeStruct and Python scalars;
    # canonicalising maps e.g. NumPy float64 to float32 as jnp.asarray would.
    if not hasattr(leaf, "dtype"):
        leaf = np.asarray(leaf)
    return tuple(leaf.shape), jax.dtypes.canonicalize_dtype(leaf.dtype)


def _check_transitions(storage: PyTree, transitions: PyTree, capacity: int) -> int:
    """Validate a batch of transitions against the storage; return its length."""
    expected = jax.tree.structure(storage)
    got = jax.tree.structure(transitions)
    if got != expected:
        raise ValueError(
            "transitions must have the pytree structure of the example "
            f"transition, {expected}; got {got}"
        )
    lengths = set()
    named = jax.tree_util.tree_flatten_with_path(transitions)[0]
    for (path, leaf), slot in zip(named, jax.tree.leaves(storage)):
        name = "transitions" + jax.tree_util.keystr(path)
        shape, dtype = _shape_and_dtype(leaf)
        item_shape = tuple(slot.shape[1:])
        if len(shape) != len(item_shape) + 1 or shape[1:] != item_shape:
            raise ValueError(
                f"{name} must have shape (n, *{item_shape}) with a leading axis "
                f"of new transitions, got shape {shape}"
            )
        if dtype != slot.dtype:
            raise ValueError(f"{name} must have dtype {slot.dtype}, got {dtype}")
        lengths.add(shape[0])
    if len(lengths) != 1:
        raise ValueError(
            "all leaves of transitions must have the same leading axis "
            f"(number of new transitions), got lengths {sorted(lengths)}"
        )
    (count,) = lengths
    if count > capacity:
        raise ValueError(
            f"number of transitions added at once must be in [0, capacity="
            f"{capacity}], got {count}"
        )
    return count


def _check_update_args(indices: jax.Array, td_errors: jax.Array) -> None:
    if jnp.shape(indices) != jnp.shape(td_errors) or jnp.ndim(indices) != 1:
        raise ValueError(
            "indices and td_errors must both have shape (batch,), got "
            f"{jnp.shape(indices)} and {jnp.shape(td_errors)}"
        )


# ----------------------------------------------------------------------------
# Ring storage, shared by both buffers.


def _init_storage(example_transition: PyTree, capacity: int, stride: int | None = None,
                  final_rows: int | None = None) -> tuple[PyTree, obs_once.NextObs | None]:
    """(storage, next-obs state): without a stride every slot holds its transition whole; with one,
    "next_obs" is left out of the storage and kept by obs_once."""
    if not jax.tree.leaves(example_transition):
        raise ValueError("example_transition must contain at least one array")

    def empty(leaf):
        shape, dtype = _shape_and_dtype(leaf)
        return jnp.zeros((capacity, *shape), dtype)

    if stride is None:
        return jax.tree.map(empty, example_transition), None
    if not (isinstance(example_transition, dict) and {"obs", "next_obs"} <= example_transition.keys()
            and _shape_and_dtype(example_transition["obs"]) == _shape_and_dtype(example_transition["next_obs"])):
        raise ValueError("with a stride, example_transition must be a dict with 'obs' and 'next_obs' of one "
                         "shape and dtype")
    others = {k: v for k, v in example_transition.items() if k != "next_obs"}
    rows = obs_once.rows_for(capacity, stride, DEFAULT_FINAL_OBS_EVERY) if final_rows is None else final_rows
    return jax.tree.map(empty, others), obs_once.init(example_transition["obs"], capacity, stride, rows)


def _whole(state) -> PyTree:
    """The storage's structure with "next_obs" (what add takes and sample gives back)."""
    if state.next_obs is None:
        return state.storage
    return {**state.storage, "next_obs": state.next_obs.finals}


def _ring_write(state, transitions: PyTree, capacity: int):
    """Write transitions at the next slots; return (storage, next_obs, positions, pos, size)."""
    count = _check_transitions(_whole(state), transitions, capacity)
    positions = (state.insert_pos + jnp.arange(count, dtype=jnp.int32)) % capacity
    next_obs = state.next_obs
    if next_obs is not None:
        next_obs = obs_once.write(next_obs, state.size, positions, transitions["obs"], transitions["next_obs"])
        transitions = {k: v for k, v in transitions.items() if k != "next_obs"}
    # count <= capacity, so the positions are distinct: say so to XLA.
    storage = jax.tree.map(
        lambda slots, new: slots.at[positions].set(new, unique_indices=True),
        state.storage,
        transitions,
    )
    insert_pos = (state.insert_pos + count) % capacity
    size = jnp.minimum(state.size + count, capacity)
    return storage, next_obs, positions, insert_pos, size


def _gather(state, indices: jax.Array) -> PyTree:
    batch = jax.tree.map(lambda slots: slots[indices], state.storage)
    if state.next_obs is None:
        return batch
    return {**batch, "next_obs": obs_once.read(state.next_obs, state.storage["obs"], state.insert_pos, indices)}


def transitions(state: UniformState | PrioritizedState, slots: jax.Array) -> PyTree:
    """The transitions stored at ``slots``, as ``sample`` gives them ("next_obs" included), whatever the layout."""
    return _gather(state, slots)


def _stored_mask(size: jax.Array, capacity: int) -> jax.Array:
    return jnp.arange(capacity, dtype=jnp.int32) < size


# ----------------------------------------------------------------------------
# Priority backends: the same few operations on a flat array of leaves (cumsum), or
# leaves with their blocks' sums and minima kept (blocks). Both see leaves (p ** alpha)
# only; alpha lives in replay.


class _PriorityIndex(NamedTuple):
    init: Callable[[], Any]
    write: Callable[[Any, jax.Array, jax.Array], Any]  # (prio, slots, leaves)
    get: Callable[[Any, jax.Array], jax.Array]  # leaves at slots
    all_leaves: Callable[[Any], jax.Array]  # (capacity,)
    min_leaf: Callable[[Any], jax.Array]  # smallest positive leaf (+inf if none)
    sample_slots: Callable[[Any, jax.Array, int], jax.Array]  # (prio, key, n)
    # (prio, key, n) -> (slots, their leaves): blocks reads the leaves for the IS weights off the rows its draw
    # gathered (None: sample_slots, then `get`), so that nothing reads the leaves after the draw (an update's
    # write then waits for no other read, and XLA writes in place instead of copying the leaves:
    # tests/test_grid_hlo.py).
    drawn_leaves: Callable | None = None


def _below(values: jax.Array, limit: jax.Array) -> jax.Array:
    """``values``, moved below ``limit`` where float32 rounding put them at or past it."""
    return jnp.minimum(values, jnp.nextafter(limit, jnp.zeros_like(limit)))


def _stratified_targets(key: jax.Array, batch_size: int, total: jax.Array) -> jax.Array:
    """One uniform draw in each of batch_size equal segments of [0, total)."""
    offsets = jax.random.uniform(key, (batch_size,), jnp.float32)
    targets = (jnp.arange(batch_size, dtype=jnp.float32) + offsets) * (total / batch_size)
    # float32 rounding can put the last draw at or past the total: keep it below.
    return _below(targets, total)


# Both backends sample in two levels, so that no float32 number compared on the way
# spans the whole total: the stratified targets choose a block of ``block`` consecutive
# leaves (sum_tree.block_size: ~sqrt(capacity)) by the blocks' sums, then a fresh uniform
# draw times the chosen block's sum chooses the slot within it.


def _prefix_sums_at_positive(values: jax.Array, axis: int) -> jax.Array:
    """Running sums along ``axis`` that step only at positive values, -inf before the first.

    A parallel prefix sum (CUB on a GPU) adds each prefix in its own order, so in
    float32 it may rise or dip across a zero value. Holding the running max and
    stepping only at positive values makes the result sorted and makes every step
    belong to a positive value, so a search for the first prefix > target can never
    land on a zero one.
    """
    prefix = jnp.where(values > 0, jnp.cumsum(values, axis=axis), -jnp.inf)
    return jax.lax.cummax(prefix, axis=axis)


def _cumsum_index(capacity: int) -> _PriorityIndex:
    block = sum_tree.block_size(capacity)
    num_blocks = -(-capacity // block)
    inner_levels = block.bit_length() - 1

    def sample_slots(leaves, key, batch_size):
        if num_blocks * block > capacity:  # static: pad the last block with zero leaves
            leaves = jnp.pad(leaves, (0, num_blocks * block - capacity))
        # Prefix sums within each block, flat: slot s's at local[s].
        local = _prefix_sums_at_positive(leaves.reshape(num_blocks, block), axis=1)
        # A block's sum is the end of its own local prefix (0 if it holds no positive
        # leaf), so a target below it always finds a positive leaf inside the block.
        block_sums = jnp.maximum(local[:, -1], 0.0)
        block_prefix = _prefix_sums_at_positive(block_sums, axis=0)
        total = jnp.maximum(block_prefix[-1], 0.0)  # -inf only for an empty buffer

        k_block, k_slot = jax.random.split(key)
        targets = _stratified_targets(k_block, batch_size, total)
        # side="right": first block whose prefix exceeds the target, a step of the
        # running max, hence a block of positive sum. Unrolled off CPU: a device-side
        # loop was ~15x slower on an H100 (see sum_tree.rolled_loops). The clip only
        # matters for an empty buffer.
        search = "scan" if sum_tree.rolled_loops() else "scan_unrolled"
        blocks = jnp.searchsorted(block_prefix, targets, side="right", method=search)
        blocks = jnp.minimum(blocks, num_blocks - 1)
        mass = block_sums[blocks]
        inner = _below(jax.random.uniform(k_slot, (batch_size,), jnp.float32) * mass, mass)

        # First slot of the block whose local prefix exceeds ``inner``: a binary search
        # of log2(block) fixed steps over the block's range of the flat array. The
        # block's last local prefix is its sum > inner, so it ends inside the block.
        flat = local.reshape(-1)

        def halve(carry):  # the answer lies in [start, start + 2 * half)
            start, half = carry
            start = jnp.where(flat[start + half - 1] <= inner, start + half, start)
            return start, half // 2

        first = (blocks * block).astype(jnp.int32)
        slots, _ = sum_tree.repeat(halve, (first, jnp.int32(block // 2)), inner_levels)
        return slots

    def min_leaf(leaves):  # empty slots (0) never count
        return jnp.min(jnp.where(leaves > 0, leaves, jnp.inf))

    return _PriorityIndex(
        init=lambda: jnp.zeros((capacity,), jnp.float32),
        write=lambda leaves, slots, values: leaves.at[slots].set(values),
        get=lambda leaves, slots: leaves[slots],
        all_leaves=lambda leaves: leaves,
        min_leaf=min_leaf,
        sample_slots=sample_slots,
    )


@flax.struct.dataclass
class BlockLeaves:
    """The "blocks" backend's state: the leaves, padded to whole blocks, and each block's sum and
    smallest positive leaf, recomputed from the leaves of every block a write touches."""

    leaves: jax.Array  # (num_blocks * block,) float32, zero past capacity
    sums: jax.Array  # (num_blocks,) float32
    mins: jax.Array  # (num_blocks,) float32, +inf for a block with no positive leaf


def _blocks_index(capacity: int) -> _PriorityIndex:
    """Flat leaves plus per-block sums and mins, kept up to date on every write.

    Sampling reads the num_blocks block sums and, per draw, one block of leaves:
    O(num_blocks + batch * block) work (65k leaves at batch 64 and 2**20 slots),
    against the cumsum backend's O(capacity) per sample call. That matters when
    batches are small and many runs are vmapped (the paper's grid: 80 runs of
    batch 64 over 2**20 slots each), where prefix sums over every run's whole
    buffer on every update would dominate. A write recomputes the sum and min of
    each block it touches from that block's leaves (never by adding
    differences), so nothing drifts and duplicate slots are harmless. Its draws
    are cumsum's but where rounding moves a target across a block edge (module
    docstring).
    """
    block = sum_tree.block_size(capacity)
    num_blocks = -(-capacity // block)

    def write(prio: BlockLeaves, slots, values):
        leaves = prio.leaves.at[slots].set(values)
        touched = slots // block
        rows = leaves.reshape(num_blocks, block)[touched]  # (n, block)
        sums = prio.sums.at[touched].set(jnp.sum(rows, axis=1))
        mins = prio.mins.at[touched].set(jnp.min(jnp.where(rows > 0, rows, jnp.inf), axis=1))
        return BlockLeaves(leaves, sums, mins)

    def sample_slots(prio: BlockLeaves, key, batch_size):
        block_prefix = _prefix_sums_at_positive(prio.sums, axis=0)
        total = jnp.maximum(block_prefix[-1], 0.0)  # -inf only for an empty buffer
        k_block, k_slot = jax.random.split(key)
        targets = _stratified_targets(k_block, batch_size, total)
        search = "scan" if sum_tree.rolled_loops() else "scan_unrolled"
        blocks = jnp.minimum(jnp.searchsorted(block_prefix, targets, side="right", method=search), num_blocks - 1)
        rows = prio.leaves.reshape(num_blocks, block)[blocks]  # (batch, block)
        local = _prefix_sums_at_positive(rows, axis=1)
        # The target inside the block is drawn against the end of the row's own prefix, so it
        # always lands on a positive leaf of the row, whatever the stored sum rounded to.
        mass = jnp.maximum(local[:, -1], 0.0)
        inner = _below(jax.random.uniform(k_slot, (batch_size,), jnp.float32) * mass, mass)
        # The row's prefixes are sorted, so the first one above `inner` is at the count of those
        # at or below it: one reduction instead of a binary search's log2(block) gathers.
        offset = jnp.sum(local <= inner[:, None], axis=1, dtype=jnp.int32)
        chosen = jnp.take_along_axis(rows, jnp.minimum(offset, block - 1)[:, None], axis=1)[:, 0]
        return (blocks * block + offset).astype(jnp.int32), chosen

    return _PriorityIndex(
        init=lambda: BlockLeaves(jnp.zeros((num_blocks * block,), jnp.float32),
                                 jnp.zeros((num_blocks,), jnp.float32), jnp.full((num_blocks,), jnp.inf)),
        write=write,
        get=lambda prio, slots: prio.leaves[slots],
        all_leaves=lambda prio: prio.leaves[:capacity],
        min_leaf=lambda prio: jnp.min(prio.mins),
        sample_slots=lambda prio, key, batch_size: sample_slots(prio, key, batch_size)[0],
        drawn_leaves=sample_slots,
    )


# ----------------------------------------------------------------------------
# The buffers.


_INDEXES = {"cumsum": _cumsum_index, "blocks": _blocks_index}


def _proportional_draw(index: _PriorityIndex, capacity: int, state, key, batch_size: int, beta,
                       weights_max: str = "buffer"):
    """(slots, IS weights) of a stratified proportional batch, the weights normalised by weights_max's
    largest (WEIGHTS_MAX)."""
    _check_batch_size(batch_size, capacity)
    _check_unit_interval("beta", beta)
    # Clamp only matters for an empty buffer, where sampling is meaningless;
    # it keeps the gathers in range.
    if index.drawn_leaves is None:
        slots = jnp.clip(index.sample_slots(state.priorities, key, batch_size), 0, capacity - 1)
        leaves = index.get(state.priorities, slots)
    else:
        slots, leaves = index.drawn_leaves(state.priorities, key, batch_size)
        slots = jnp.clip(slots, 0, capacity - 1)
    # Stored items are exactly the positive leaves, since eps > 0.
    min_leaf = index.min_leaf(state.priorities) if weights_max == "buffer" else jnp.min(leaves)
    # (N P_i)^-beta / (N P_min)^-beta == (leaf_i / leaf_min)^-beta: N and the
    # total cancel, and the ratio is exactly 1 when all leaves are equal.
    weights = (leaves / min_leaf) ** (-jnp.asarray(beta, jnp.float32))
    return slots, weights


def _uniform_slots(size, key, batch_size: int):
    """batch_size i.i.d. uniform draws from the stored slots [0, size)."""
    return jax.random.randint(key, (batch_size,), 0, jnp.maximum(size, 1), dtype=jnp.int32)


def uniform_draw(size, key: jax.Array, batch_size: int) -> jax.Array:
    """batch_size i.i.d. uniform slots of [0, size): what `uniform_slots` draws, from a count alone."""
    return _uniform_slots(size, key, batch_size)


def uniform_slots(state: UniformState | PrioritizedState, key: jax.Array, batch_size: int) -> jax.Array:
    """batch_size i.i.d. uniform slots of the stored items of either buffer's state, whatever its
    priorities (e.g. the states parameter noise measures its distance on)."""
    return _uniform_slots(state.size, key, batch_size)


def prioritized(
    capacity: int, alpha=0.6, eps=1e-6, method: str = "cumsum", stride: int | None = None,
    final_rows: int | None = None, weights_max: str = "buffer",
) -> ReplayBuffer:
    """Proportional prioritized replay (see the module docstring).

    Args:
      capacity: number of slots (static int).
      alpha: priority exponent in [0, 1]; may be traced (checked only if concrete).
      eps: added to |td| so no stored item has zero priority; > 0, may be traced.
      method: "cumsum" (prefix sums + binary searches) or "blocks" (per-block sums kept
        beside the leaves: for small batches and many vmapped runs), both in two levels (blocks, then a slot within the block; module
        docstring).
      stride, final_rows: the storage's layout (``_check_layout``; module docstring).
      weights_max: "buffer" (the IS weights over the largest any stored item could get, deepq's) or
        "batch" (over the batch's largest): WEIGHTS_MAX.
    """
    capacity = _check_capacity(capacity)
    _check_layout(capacity, stride, final_rows)
    _check_unit_interval("alpha", alpha)
    _check_eps(eps)
    _check_method(method)
    _check_weights_max(weights_max)
    index = _INDEXES[method](capacity)

    def init(example_transition: PyTree) -> PrioritizedState:
        storage, next_obs = _init_storage(example_transition, capacity, stride, final_rows)
        return PrioritizedState(
            storage=storage,
            size=jnp.zeros((), jnp.int32),
            insert_pos=jnp.zeros((), jnp.int32),
            priorities=index.init(),
            # 1 ** alpha == 1 for every alpha, so this is "priority 1" in p space too.
            max_priority=jnp.ones((), jnp.float32),
            next_obs=next_obs,
        )

    def add(state: PrioritizedState, transitions: PyTree) -> PrioritizedState:
        storage, next_obs, positions, insert_pos, size = _ring_write(state, transitions, capacity)
        new_leaves = jnp.broadcast_to(state.max_priority, positions.shape)
        return state.replace(
            storage=storage,
            next_obs=next_obs,
            size=size,
            insert_pos=insert_pos,
            priorities=index.write(state.priorities, positions, new_leaves),
        )

    def sample(state: PrioritizedState, key: jax.Array, batch_size: int, beta):
        slots, weights = _proportional_draw(index, capacity, state, key, batch_size, beta, weights_max)
        return _gather(state, slots), slots, weights

    def update(state: PrioritizedState, indices: jax.Array, td_errors: jax.Array):
        _check_update_args(indices, td_errors)
        leaves = (jnp.abs(td_errors).astype(jnp.float32) + eps) ** alpha
        leaves = leaves.astype(jnp.float32)
        # Out-of-range indices would write into padding leaves or internal nodes.
        slots = jnp.clip(indices.astype(jnp.int32), 0, capacity - 1)
        return state.replace(
            priorities=index.write(state.priorities, slots, leaves),
            max_priority=jnp.maximum(state.max_priority, jnp.max(leaves)),
        )

    def probabilities(state: PrioritizedState) -> jax.Array:
        leaves = index.all_leaves(state.priorities)
        total = jnp.sum(leaves)
        return jnp.where(total > 0, leaves / jnp.where(total > 0, total, 1.0), 0.0)

    return ReplayBuffer(init, add, sample, update, probabilities, capacity)


def uniform(capacity: int, stride: int | None = None, final_rows: int | None = None) -> ReplayBuffer:
    """Uniform replay with the prioritized interface (unit weights, no-op update)."""
    capacity = _check_capacity(capacity)
    _check_layout(capacity, stride, final_rows)

    def init(example_transition: PyTree) -> UniformState:
        storage, next_obs = _init_storage(example_transition, capacity, stride, final_rows)
        return UniformState(
            storage=storage,
            size=jnp.zeros((), jnp.int32),
            insert_pos=jnp.zeros((), jnp.int32),
            next_obs=next_obs,
        )

    def add(state: UniformState, transitions: PyTree) -> UniformState:
        storage, next_obs, _, insert_pos, size = _ring_write(state, transitions, capacity)
        return state.replace(storage=storage, next_obs=next_obs, size=size, insert_pos=insert_pos)

    def sample(state: UniformState, key: jax.Array, batch_size: int, beta=1.0):
        _check_batch_size(batch_size, capacity)
        _check_unit_interval("beta", beta)
        slots = _uniform_slots(state.size, key, batch_size)
        return _gather(state, slots), slots, jnp.ones((batch_size,), jnp.float32)

    def update(state: UniformState, indices: jax.Array, td_errors: jax.Array):
        _check_update_args(indices, td_errors)
        return state

    def probabilities(state: UniformState) -> jax.Array:
        stored = _stored_mask(state.size, capacity)
        return jnp.where(stored, 1.0 / jnp.maximum(state.size, 1).astype(jnp.float32), 0.0)

    return ReplayBuffer(init, add, sample, update, probabilities, capacity)

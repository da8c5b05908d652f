"""Replay buffers as pure functions over a pytree state.

Two buffers share one interface, :class:`ReplayBuffer` (a NamedTuple of pure
functions, in the style of Optax and Flashbax)::

    buf = replay.prioritized(capacity=1_000_000, alpha=0.6, eps=1e-6)  # method="cumsum" (default) or "tree"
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
``[0, size)``.

Prioritized replay (Schaul et al., 2016, proportional variant):

- priority ``p = |td| + eps``; a slot's *leaf* is ``p ** alpha``;
- ``P(i) = leaf_i / sum_k leaf_k`` over stored items;
- new items get the largest leaf ever written (1.0 before any update), kept as
  ``state.max_priority`` in leaf (``p ** alpha``) space, so a new item's leaf
  equals that value bit for bit;
- sampling is stratified: the total mass is cut into ``batch_size`` equal
  segments and one target is drawn uniformly in each;
- IS weights ``w_i = (N P(i)) ** -beta / max_j (N P(j)) ** -beta`` with the max
  over stored items, computed as ``(leaf_i / min_leaf) ** -beta``, which is the
  same number with one rounding step fewer; ``alpha = 0`` gives exactly uniform
  probabilities and weights of exactly 1.

``method="tree"`` keeps a sum tree and a min tree (:mod:`pddpg_jax.sum_tree`):
O(log capacity) work per item, but one small kernel per tree level (~22 levels
at 4M slots) for every add, sample and update. ``method="cumsum"`` keeps only the
flat leaves and does a prefix sum plus binary search per sample call: O(capacity)
work in a few large, parallel kernels; add and update are a single scatter. On
an H100 (experiments/bench_replay.py, jax 0.11.2) cumsum was faster for
sample+update at every size measured, e.g. 101 vs 182 us at 2**22 slots and
batch 256, and ~5x faster to add. The tree's descent is more accurate for
priorities far below the total's float32 ulp.
"""

from __future__ import annotations

from typing import Any, Callable, NamedTuple

import flax.struct
import jax
import jax.numpy as jnp
import numpy as np

from pddpg_jax import sum_tree

# Slot and tree-node indices are int32; a tree over 2**30 leaves has 2**31 nodes.
MAX_CAPACITY = 2**30
METHODS = ("tree", "cumsum")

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


@flax.struct.dataclass
class PrioritizedState:
    storage: PyTree  # arrays with leading axis capacity
    size: jax.Array  # int32 (), number of stored items
    insert_pos: jax.Array  # int32 (), next slot to write (the oldest once full)
    priorities: Any  # sum_tree.SumMinTree ("tree") or (capacity,) leaves ("cumsum")
    max_priority: jax.Array  # float32 (), largest leaf (p ** alpha) ever written


def stored_count(state: UniformState | PrioritizedState) -> jax.Array:
    """Number of items in the buffer (int32 array); same as ``state.size``."""
    return state.size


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


def _init_storage(example_transition: PyTree, capacity: int) -> PyTree:
    if not jax.tree.leaves(example_transition):
        raise ValueError("example_transition must contain at least one array")

    def empty(leaf):
        shape, dtype = _shape_and_dtype(leaf)
        return jnp.zeros((capacity, *shape), dtype)

    return jax.tree.map(empty, example_transition)


def _ring_write(state, transitions: PyTree, capacity: int):
    """Write transitions at the next slots; return (storage, positions, pos, size)."""
    count = _check_transitions(state.storage, transitions, capacity)
    positions = (state.insert_pos + jnp.arange(count, dtype=jnp.int32)) % capacity
    # count <= capacity, so the positions are distinct: say so to XLA.
    storage = jax.tree.map(
        lambda slots, new: slots.at[positions].set(new, unique_indices=True),
        state.storage,
        transitions,
    )
    insert_pos = (state.insert_pos + count) % capacity
    size = jnp.minimum(state.size + count, capacity)
    return storage, positions, insert_pos, size


def _gather(storage: PyTree, indices: jax.Array) -> PyTree:
    return jax.tree.map(lambda slots: slots[indices], storage)


def _stored_mask(size: jax.Array, capacity: int) -> jax.Array:
    return jnp.arange(capacity, dtype=jnp.int32) < size


# ----------------------------------------------------------------------------
# Priority backends: the same few operations on either a sum/min tree or a flat
# array of leaves. Both see leaves (p ** alpha) only; alpha lives in replay.


class _PriorityIndex(NamedTuple):
    init: Callable[[], Any]
    write: Callable[[Any, jax.Array, jax.Array], Any]  # (prio, slots, leaves)
    get: Callable[[Any, jax.Array], jax.Array]  # leaves at slots
    all_leaves: Callable[[Any], jax.Array]  # (capacity,)
    min_leaf: Callable[[Any], jax.Array]  # smallest positive leaf (+inf if none)
    sample_slots: Callable[[Any, jax.Array, int], jax.Array]  # (prio, key, n)


def _stratified_targets(key: jax.Array, batch_size: int, total: jax.Array) -> jax.Array:
    """One uniform draw in each of batch_size equal segments of [0, total)."""
    offsets = jax.random.uniform(key, (batch_size,), jnp.float32)
    targets = (jnp.arange(batch_size, dtype=jnp.float32) + offsets) * (total / batch_size)
    # float32 rounding can put the last draw at or past the total: keep it below.
    return jnp.minimum(targets, jnp.nextafter(total, jnp.zeros_like(total)))


def _tree_index(capacity: int) -> _PriorityIndex:
    def sample_slots(tree, key, batch_size):
        targets = _stratified_targets(key, batch_size, sum_tree.total(tree))
        return sum_tree.find(tree, targets)

    return _PriorityIndex(
        init=lambda: sum_tree.init(capacity),
        write=sum_tree.set_leaves,
        get=sum_tree.get,
        all_leaves=lambda tree: sum_tree.leaves(tree, capacity),
        min_leaf=sum_tree.min_leaf,
        sample_slots=sample_slots,
    )


def _cumsum_index(capacity: int) -> _PriorityIndex:
    def prefix_sums_at_positive_leaves(leaves):
        # A parallel prefix sum (CUB on a GPU) adds each prefix in its own order,
        # so in float32 it may rise or dip across a zero leaf. Holding the
        # running max and stepping only at positive leaves makes the array
        # sorted and makes every step belong to a positive leaf, so the search
        # below (first prefix > target) can never land on an empty slot.
        prefix = jnp.where(leaves > 0, jnp.cumsum(leaves), -jnp.inf)
        return jax.lax.cummax(prefix)

    def sample_slots(leaves, key, batch_size):
        prefix = prefix_sums_at_positive_leaves(leaves)
        targets = _stratified_targets(key, batch_size, prefix[-1])
        # side="right": first slot whose prefix exceeds the target. Unrolled off
        # CPU: a device-side loop was ~15x slower on an H100 (see sum_tree).
        search = "scan" if sum_tree.rolled_loops() else "scan_unrolled"
        return jnp.searchsorted(prefix, targets, side="right", method=search)

    def min_leaf(leaves):  # masked like the min tree: empty slots (0) never count
        return jnp.min(jnp.where(leaves > 0, leaves, jnp.inf))

    return _PriorityIndex(
        init=lambda: jnp.zeros((capacity,), jnp.float32),
        write=lambda leaves, slots, values: leaves.at[slots].set(values),
        get=lambda leaves, slots: leaves[slots],
        all_leaves=lambda leaves: leaves,
        min_leaf=min_leaf,
        sample_slots=sample_slots,
    )


# ----------------------------------------------------------------------------
# The buffers.


def prioritized(
    capacity: int, alpha=0.6, eps=1e-6, method: str = "cumsum"
) -> ReplayBuffer:
    """Proportional prioritized replay (see the module docstring).

    Args:
      capacity: number of slots (static int). The tree uses the next power of two.
      alpha: priority exponent in [0, 1]; may be traced (checked only if concrete).
      eps: added to |td| so no stored item has zero priority; > 0, may be traced.
      method: "tree" (sum tree descent) or "cumsum" (prefix sum + binary search).
    """
    capacity = _check_capacity(capacity)
    _check_unit_interval("alpha", alpha)
    _check_eps(eps)
    _check_method(method)
    index = _tree_index(capacity) if method == "tree" else _cumsum_index(capacity)

    def init(example_transition: PyTree) -> PrioritizedState:
        return PrioritizedState(
            storage=_init_storage(example_transition, capacity),
            size=jnp.zeros((), jnp.int32),
            insert_pos=jnp.zeros((), jnp.int32),
            priorities=index.init(),
            # 1 ** alpha == 1 for every alpha, so this is "priority 1" in p space too.
            max_priority=jnp.ones((), jnp.float32),
        )

    def add(state: PrioritizedState, transitions: PyTree) -> PrioritizedState:
        storage, positions, insert_pos, size = _ring_write(state, transitions, capacity)
        new_leaves = jnp.broadcast_to(state.max_priority, positions.shape)
        return state.replace(
            storage=storage,
            size=size,
            insert_pos=insert_pos,
            priorities=index.write(state.priorities, positions, new_leaves),
        )

    def sample(state: PrioritizedState, key: jax.Array, batch_size: int, beta):
        _check_batch_size(batch_size, capacity)
        _check_unit_interval("beta", beta)
        # Clamp only matters for an empty buffer, where sampling is meaningless;
        # it keeps the gathers in range.
        slots = jnp.clip(index.sample_slots(state.priorities, key, batch_size), 0, capacity - 1)
        leaves = index.get(state.priorities, slots)
        # Stored items are exactly the positive leaves, since eps > 0.
        min_leaf = index.min_leaf(state.priorities)
        # (N P_i)^-beta / (N P_min)^-beta == (leaf_i / leaf_min)^-beta: N and the
        # total cancel, and the ratio is exactly 1 when all leaves are equal.
        weights = (leaves / min_leaf) ** (-jnp.asarray(beta, jnp.float32))
        return _gather(state.storage, slots), slots, weights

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
        total = jnp.sum(leaves) if method == "cumsum" else sum_tree.total(state.priorities)
        return jnp.where(total > 0, leaves / jnp.where(total > 0, total, 1.0), 0.0)

    return ReplayBuffer(init, add, sample, update, probabilities, capacity)


def uniform(capacity: int) -> ReplayBuffer:
    """Uniform replay with the prioritized interface (unit weights, no-op update)."""
    capacity = _check_capacity(capacity)

    def init(example_transition: PyTree) -> UniformState:
        return UniformState(
            storage=_init_storage(example_transition, capacity),
            size=jnp.zeros((), jnp.int32),
            insert_pos=jnp.zeros((), jnp.int32),
        )

    def add(state: UniformState, transitions: PyTree) -> UniformState:
        storage, _, insert_pos, size = _ring_write(state, transitions, capacity)
        return state.replace(storage=storage, size=size, insert_pos=insert_pos)

    def sample(state: UniformState, key: jax.Array, batch_size: int, beta=1.0):
        _check_batch_size(batch_size, capacity)
        _check_unit_interval("beta", beta)
        slots = jax.random.randint(
            key, (batch_size,), 0, jnp.maximum(state.size, 1), dtype=jnp.int32
        )
        return _gather(state.storage, slots), slots, jnp.ones((batch_size,), jnp.float32)

    def update(state: UniformState, indices: jax.Array, td_errors: jax.Array):
        _check_update_args(indices, td_errors)
        return state

    def probabilities(state: UniformState) -> jax.Array:
        stored = _stored_mask(state.size, capacity)
        return jnp.where(stored, 1.0 / jnp.maximum(state.size, 1).astype(jnp.float32), 0.0)

    return ReplayBuffer(init, add, sample, update, probabilities, capacity)

"""Replay storage that holds each observation once: a transition's next_obs is read from the slot of
the transition `stride` slots later, and kept apart only where it differs from that one's obs.

The trainer adds the transitions of all num_envs envs at every step, in consecutive slots, so env
j's next transition lies `stride = num_envs` slots later (global write order, modulo the capacity:
any capacity >= stride works). Its obs is this transition's next_obs, bit for bit, unless the
episode ended here: then it is the next episode's first obs, and the true final one is kept in
`finals`, a ring of a few rows. Which transitions need a row is not told but seen: when a
transition is written, its predecessor's next_obs (the transition `stride` before it) is compared
bit for bit with its obs, and only a mismatch takes a row. So what is read back always equals what
was added, whatever the caller stores, while `finals` does not overflow: it holds `rows` rows, one
per episode end among the stored transitions (at most one per env per episode), e.g. capacity / 10
+ num_envs while the stored episodes average at least 10 steps. When more are needed the oldest
row is overwritten and `lost` counts the stored transitions whose next_obs that took (they then
read another transition's final obs, or their successor's obs). n-step transitions (next_obs n steps on) match nothing:
store those with next_obs in every slot (replay's layout without a stride).

The newest `stride` transitions' successors are not written yet: their next_obs are `pending`.
A slot older than that has its successor stored: the ring overwrites the oldest slot first, so a
slot's successor, written `stride` slots after it, outlives it.
"""
from __future__ import annotations

import flax.struct
import jax
import jax.numpy as jnp


@flax.struct.dataclass
class NextObs:
    pending: jax.Array   # (stride, *obs): next_obs of the newest stride transitions, oldest first
    finals: jax.Array    # (rows, *obs): next_obs kept apart (where the successor's obs differs)
    owner: jax.Array     # (rows,) int32: the slot whose next_obs each row holds, -1: none yet
    final_of: jax.Array  # (capacity,) int32: the row holding a slot's next_obs, -1: its successor's obs
    next_row: jax.Array  # int32 (): the row of finals written next (the oldest once all are used)
    lost: jax.Array      # int32 (): rows overwritten while their transition was stored (see above)


def rows_for(capacity: int, stride: int, every: int) -> int:
    """Rows of `finals`: one per `every` slots, plus one per stream (the episodes cut by the ring's ends)."""
    return -(-capacity // every) + stride


def init(example_obs: jax.Array, capacity: int, stride: int, rows: int) -> NextObs:
    shape, dtype = jnp.shape(example_obs), jnp.asarray(example_obs).dtype
    return NextObs(
        pending=jnp.zeros((stride, *shape), dtype), finals=jnp.zeros((rows, *shape), dtype),
        owner=jnp.full((rows,), -1, jnp.int32), final_of=jnp.full((capacity,), -1, jnp.int32),
        next_row=jnp.zeros((), jnp.int32), lost=jnp.zeros((), jnp.int32))


def _same_bits(a: jax.Array, b: jax.Array) -> jax.Array:
    """(k,) whether rows of a and b are equal bit for bit (NaN equals itself, -0.0 is not 0.0)."""
    if jnp.issubdtype(a.dtype, jnp.floating):
        bits = {2: jnp.uint16, 4: jnp.uint32, 8: jnp.uint64}[a.dtype.itemsize]
        a, b = jax.lax.bitcast_convert_type(a, bits), jax.lax.bitcast_convert_type(b, bits)
    return jnp.all((a == b).reshape(a.shape[0], -1), axis=1)


def write(nxt: NextObs, size: jax.Array, positions: jax.Array, obs: jax.Array, next_obs: jax.Array) -> NextObs:
    """The next-obs bookkeeping of an add: `positions` (k,) are the new transitions' slots, `size` the
    number stored before the add, obs / next_obs (k, *obs) the new transitions' own."""
    stride, rows, capacity = nxt.pending.shape[0], nxt.finals.shape[0], nxt.final_of.shape[0]
    count = positions.shape[0]
    if count == 0:
        return nxt
    chain = jnp.concatenate([nxt.pending, next_obs])  # next_obs of the slots stride before the new ones, on
    before, i = chain[:count], jnp.arange(count)
    predecessor = jnp.mod(positions - stride, capacity)
    # The predecessor was stored, and this add does not overwrite it (only an add of nearly capacity does).
    stored = (size + i >= stride) & (i + capacity - stride >= count)
    apart = stored & ~_same_bits(before, obs)
    rank = jnp.cumsum(apart) - 1
    needed = rank[-1] + 1
    dropped = jnp.maximum(needed - rows, 0)  # an add that needs more rows than there are keeps its last ones
    kept = apart & (rank >= dropped)
    row = jnp.mod(nxt.next_row + rank - dropped, rows)
    # final_of and owner are read first, as they came in, then written once each. A row's previous owner
    # lost it to this add unless the owner is one of the slots being overwritten now (positions: a
    # contiguous run of the ring).
    previous = nxt.owner[row]
    still_pointing = nxt.final_of[jnp.maximum(previous, 0)]
    being_overwritten = jnp.mod(previous - positions[0], capacity) < count
    overwritten = kept & (previous >= 0) & (still_pointing == row) & ~being_overwritten
    # The writes take their slots through what was read (both are >= -1 always), so XLA orders the reads
    # first and writes both arrays in place: unordered, it copied them whole on every add (s32[capacity]
    # per run: tests/test_grid_hlo.py).
    kept = kept & (previous >= -1) & (still_pointing >= -1)
    to_row = jnp.where(kept, row, rows)  # out of range: not written
    # The new transitions' successors are not written yet (-1), and the predecessors get their rows: the
    # two sets of slots are apart (a kept predecessor is not overwritten by this add: `stored`).
    slots = jnp.concatenate([positions, jnp.where(kept, predecessor, capacity)])
    values = jnp.concatenate([jnp.full((count,), -1, jnp.int32), row.astype(jnp.int32)])
    final_of = nxt.final_of.at[slots].set(values, mode="drop")
    return NextObs(
        pending=chain[count:], finals=nxt.finals.at[to_row].set(before, mode="drop"),
        owner=nxt.owner.at[to_row].set(predecessor, mode="drop"), final_of=final_of,
        next_row=jnp.mod(nxt.next_row + needed - dropped, rows).astype(jnp.int32),
        lost=nxt.lost + jnp.sum(overwritten, dtype=jnp.int32) + dropped.astype(jnp.int32))


def read(nxt: NextObs, obs_slots: jax.Array, insert_pos: jax.Array, slots: jax.Array) -> jax.Array:
    """The next_obs of the transitions at `slots` (obs_slots: the ring's obs, (capacity, *obs))."""
    stride, capacity = nxt.pending.shape[0], nxt.final_of.shape[0]
    age = jnp.mod(insert_pos - 1 - slots, capacity)  # 0: the newest slot
    row = nxt.final_of[slots]
    successor = obs_slots[jnp.mod(slots + stride, capacity)]
    expand = lambda mask: mask.reshape(mask.shape + (1,) * (successor.ndim - 1))
    stored = jnp.where(expand(row >= 0), nxt.finals[jnp.maximum(row, 0)], successor)
    pending = nxt.pending[jnp.clip(stride - 1 - age, 0, stride - 1)]
    return jnp.where(expand(age < stride), pending, stored)

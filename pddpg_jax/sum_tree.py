"""Array sum tree (with a min tree beside it) for proportional prioritized replay.

Layout: flat float32 arrays; ``P`` is the capacity rounded up to a power of two.
Node ``k`` has children ``2k`` and ``2k + 1``; the root is node 1 (index 0 is
unused); leaf ``i`` lives at ``sums[P + i]``.

- ``sums`` holds leaf priorities (0 for an empty slot) and, in each parent,
  ``left + right``.
- ``mins`` (length ``P``) holds, in each parent, the smallest positive leaf
  below it (``+inf`` if none), so ``mins[1]`` is the smallest stored priority,
  which is what the importance-sampling weights are normalised by. Leaves are
  not duplicated in ``mins``: a leaf's min value is read from ``sums`` (an empty
  slot, leaf 0, counts as ``+inf``), which saves a scatter per write and keeps
  the two trees from ever disagreeing about a leaf.

Every write recomputes the ancestors of the written leaves from their children,
one level at a time. Parents are therefore always exactly ``left + right`` in
float32: the root cannot drift away from the leaves however many updates happen,
and duplicate indices in one write all compute the same parent value, so they
are harmless. All functions are pure and work under ``jit`` and ``vmap``.

Searching: :func:`find` descends from the root with one float32 target over
the whole total, so the leaf boundaries it resolves are quantised to the float32
spacing near the total (0.06 at a total of 1e6, where a mean leaf is ~1).
:func:`find_in_blocks`, which the replay buffer samples with, descends only to
the node of a block of ``block_size`` (~sqrt of the leaf count) leaves and
restarts there with a fresh target in that block's own sum, so every comparison
below the block's node is against sums of at most one block.
"""

from __future__ import annotations

import flax.struct
import jax
import jax.numpy as jnp


@flax.struct.dataclass
class SumMinTree:
    sums: jax.Array  # (2P,) float32: leaves at [P, 2P), node k = sums[2k] + sums[2k+1]
    mins: jax.Array  # (P,) float32: internal nodes only, min positive leaf below


def num_leaves(capacity: int) -> int:
    """Smallest power of two >= capacity (the tree's leaf count P)."""
    return 1 << max(int(capacity) - 1, 0).bit_length()


def init(capacity: int) -> SumMinTree:
    """An empty tree with room for ``capacity`` leaves."""
    leaf_count = num_leaves(capacity)
    return SumMinTree(
        sums=jnp.zeros((2 * leaf_count,), jnp.float32),
        mins=jnp.full((leaf_count,), jnp.inf, jnp.float32),
    )


def _num_leaves_of(tree: SumMinTree) -> int:
    # Static: read from the shape, so it costs nothing at run time.
    return tree.sums.shape[-1] // 2


def _depth(tree: SumMinTree) -> int:
    return _num_leaves_of(tree).bit_length() - 1


def total(tree: SumMinTree) -> jax.Array:
    """Sum of all leaves (the root)."""
    return tree.sums[1]


def _as_min_leaf(leaf: jax.Array) -> jax.Array:
    # Empty slots (leaf 0) must never be the minimum.
    return jnp.where(leaf > 0, leaf, jnp.inf)


def min_leaf(tree: SumMinTree) -> jax.Array:
    """Smallest positive leaf (``+inf`` when the tree is empty)."""
    if _num_leaves_of(tree) == 1:  # static: the root is the only leaf
        return _as_min_leaf(tree.sums[1])
    return tree.mins[1]


def get(tree: SumMinTree, positions: jax.Array) -> jax.Array:
    """Leaf values at ``positions`` (slot indices in ``[0, capacity)``)."""
    return tree.sums[positions + _num_leaves_of(tree)]


def leaves(tree: SumMinTree, capacity: int) -> jax.Array:
    """All ``capacity`` leaf values, in slot order."""
    first = _num_leaves_of(tree)
    return tree.sums[first : first + capacity]


def rolled_loops() -> bool:
    """Whether per-level loops should be rolled (``fori_loop``) rather than unrolled.

    Unrolled on accelerators, where each iteration of a device loop costs a
    round trip to the host (measured on an H100: a rolled 22-level descent was
    ~10x slower). Rolled on CPU, where the loop runs as fast or faster and
    compiles several times faster. Decided at trace time; both forms run the
    same loop body, so they compute the same bits.
    """
    return jax.default_backend() == "cpu"


def repeat(body, carry, count: int):
    """``carry = body(carry)``, ``count`` (static) times: one step per tree level."""
    if rolled_loops():
        return jax.lax.fori_loop(0, count, lambda _, c: body(c), carry)
    for _ in range(count):
        carry = body(carry)
    return carry


def set_leaves(tree: SumMinTree, positions: jax.Array, values: jax.Array) -> SumMinTree:
    """Write ``values`` at leaf ``positions`` and recompute their ancestors.

    With duplicate positions, which value lands is unspecified (as for any XLA
    scatter), but the tree stays consistent: each parent is recomputed from
    whatever its children hold once the write is done.
    """
    nodes = positions.astype(jnp.int32) + _num_leaves_of(tree)
    sums = tree.sums.at[nodes].set(values.astype(jnp.float32))
    if _depth(tree) == 0:  # a single leaf is its own root
        return SumMinTree(sums=sums, mins=tree.mins)

    def write_parents(nodes, sums, mins, children_mins):
        parents = nodes // 2
        left, right = 2 * parents, 2 * parents + 1
        # Read all children before writing this level: then XLA can update
        # both arrays in place instead of copying them.
        left_sum, right_sum = sums[left], sums[right]
        left_min, right_min = children_mins(sums, mins, left, right)
        sums = sums.at[parents].set(left_sum + right_sum)
        mins = mins.at[parents].set(jnp.minimum(left_min, right_min))
        return parents, sums, mins

    def leaf_mins(sums, mins, left, right):  # children are leaves: read them from sums
        return _as_min_leaf(sums[left]), _as_min_leaf(sums[right])

    def node_mins(sums, mins, left, right):
        return mins[left], mins[right]

    carry = write_parents(nodes, sums, tree.mins, leaf_mins)
    carry = repeat(lambda c: write_parents(*c, node_mins), carry, _depth(tree) - 1)
    _, sums, mins = carry
    return SumMinTree(sums=sums, mins=mins)


def block_size(capacity: int) -> int:
    """Leaves per block of the two-level samplers (static): a power of two near
    ``sqrt(num_leaves(capacity))``, the larger one for an odd number of levels (2**10 at
    2**20 slots, 2**11 at 2**21 and 2**22), so that neither level sums many more leaves than
    the other."""
    depth = num_leaves(capacity).bit_length() - 1
    return 1 << ((depth + 1) // 2)


def _descend(tree: SumMinTree, nodes: jax.Array, targets: jax.Array, levels: int) -> jax.Array:
    """Walk ``levels`` (static) levels down from ``nodes``, toward the mass ``targets``
    (measured from each node's left edge). A child whose sum is 0 is never entered."""

    def step(carry):
        nodes, targets = carry
        left = 2 * nodes
        left_sum, right_sum = tree.sums[left], tree.sums[left + 1]
        go_right = ((targets >= left_sum) & (right_sum > 0)) | (left_sum <= 0)
        return (
            jnp.where(go_right, left + 1, left),
            jnp.where(go_right, targets - left_sum, targets),
        )

    nodes, _ = repeat(step, (nodes, targets.astype(jnp.float32)), levels)
    return nodes


def find(tree: SumMinTree, targets: jax.Array) -> jax.Array:
    """Slot index of the leaf holding prefix-sum mass ``targets`` (vectorised).

    One descent from the root for all targets at once. A child whose sum is 0 is
    never entered: since each parent is exactly ``left + right``, a positive
    parent has a positive child, so the descent always ends on a positive leaf,
    even when float32 rounding pushes a target past its subtree's mass.

    Each target is compared with sums over the whole tree, so the leaf boundaries
    it resolves are quantised to the float32 spacing near the total (~0.06 at a
    total of 1e6); :func:`find_in_blocks` avoids that.
    """
    root = jnp.ones(targets.shape, jnp.int32)
    return _descend(tree, root, targets, _depth(tree)) - _num_leaves_of(tree)


def find_in_blocks(
    tree: SumMinTree, targets: jax.Array, fractions: jax.Array, block: int
) -> jax.Array:
    """Two-level search: ``targets`` (mass in ``[0, total)``) choose a block of ``block``
    leaves (a power of two <= the leaf count, static), ``fractions`` (in ``[0, 1)``) a leaf
    within it, in proportion to the leaves. Vectorised over both.

    The block is the subtree node ``log2(block)`` levels above the leaves that the
    descent of :func:`find` passes through; there the descent restarts with the target
    ``fractions * sums[node]``, kept below that sum, so no float32 number compared on the
    way spans more than one block's mass in the lower levels. For uniform ``fractions``,
    leaf i is drawn with probability ``leaf_i / sums[block]`` times that of its block,
    each resolved to about 2**-24 of the mass it is compared against. Like :func:`find`,
    the descent never enters a zero child, so it ends on a positive leaf whenever the
    total is positive.
    """
    inner_levels = block.bit_length() - 1
    if block < 1 or block != 1 << inner_levels or inner_levels > _depth(tree):
        raise ValueError(f"block must be a power of two <= {_num_leaves_of(tree)}, got {block}")
    root = jnp.ones(targets.shape, jnp.int32)
    nodes = _descend(tree, root, targets, _depth(tree) - inner_levels)
    mass = tree.sums[nodes]
    inner = jnp.minimum(fractions.astype(jnp.float32) * mass, jnp.nextafter(mass, jnp.zeros_like(mass)))
    return _descend(tree, nodes, inner, inner_levels) - _num_leaves_of(tree)

"""What the replay's two-level samplers share: their block geometry and their loops over levels.

The slots are cut into blocks of `block_size` (~sqrt of the slots rounded up to a power of two); a
draw chooses a block by the blocks' sums, then a slot inside it (replay.py). The sum tree this module
once held (O(log capacity) per item, one small kernel per level) was slower than prefix sums on an
H100 at every size measured (experiments/results/replay.md) and is gone; the name stays.
"""

from __future__ import annotations

import jax

def num_leaves(capacity: int) -> int:
    """Smallest power of two >= capacity: the slots the blocks cover."""
    return 1 << max(int(capacity) - 1, 0).bit_length()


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
    """``carry = body(carry)``, ``count`` (static) times: one step per level of a binary search."""
    if rolled_loops():
        return jax.lax.fori_loop(0, count, lambda _, c: body(c), carry)
    for _ in range(count):
        carry = body(carry)
    return carry


def block_size(capacity: int) -> int:
    """Leaves per block of the two-level samplers (static): a power of two near
    ``sqrt(num_leaves(capacity))``, the larger one for an odd number of levels (2**10 at
    2**20 slots, 2**11 at 2**21 and 2**22), so that neither level sums many more leaves than
    the other."""
    depth = num_leaves(capacity).bit_length() - 1
    return 1 << ((depth + 1) // 2)

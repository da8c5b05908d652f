"""The fused update's four Pallas kernels, and how a program walks its batch.

  critic_td_grads          TD target (target actor and target critic forward), the critic's forward and
                           backward on the IS-weighted TD loss: partial gradients per batch tile, TD errors
  critic_adam_soft_update  Adam (optax.adam, bias correction included) on the tiles' partials summed, the
                           L2 term and the soft target update, over the critic's packed arrays
  actor_dpg_grads          mu(s), Q(s, mu(s)) and the backward pass through the critic into the actor
  actor_adam_soft_update   the same for the actor

On a GPU they go through Pallas' Triton lowering (named: JAX's default is Mosaic GPU); anywhere else
they run in Pallas' interpreter (tests, CI). A gradient program walks its tile a few rows at a time
(`Tiling`, by width), so that what it holds fits in registers, and addresses its weights at an opaque
zero offset (`_RowsAt`) so that the compiler keeps their addresses inside that loop. Under `jax.vmap`
(runs of a grid) Pallas adds the run axis to each kernel's grid, so vmapped runs stay four kernels.
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import lax
from jax.experimental import pallas as pl
from jax.experimental.pallas import triton as pl_triton

from pddpg_jax.config import INT32_MAX
from pddpg_jax.experimental.fused.layout import MIN_DIM, Adam, Shapes, padded
from pddpg_jax.experimental.fused.maths import (Products, actor_backward, actor_forward, critic_backward,
                                                critic_forward)

ADAM_B1, ADAM_B2, ADAM_EPS = 0.9, 0.999, 1e-8  # optax.adam's defaults
ROWS_PER_PROGRAM = 64                           # batch rows per program of a gradient kernel
NUM_WARPS = 4                                   # Triton's default
ADAM_BLOCK = 1024                               # parameters per program of an Adam kernel

class Tiling(NamedTuple):
    """How a gradient program walks its rows. Every (rows, width) activation a program keeps for its
    backward pass lives in registers: at 64 rows x 256 wide that is 128 of a thread's 255 each, so
    ptxas spills. The rows of one step shrink as the layers widen (experiments/results/fused_resources.md)."""
    rows: int       # batch rows per step (the matrix products' height); a program loops over its steps
    program_rows: int  # batch rows per program (its partial gradients are the Adam kernel's to sum)
    chunk: int      # weight rows (or columns) per matrix product: Triton stages that slice in shared memory
    num_warps: int
    num_stages: int  # 1: Triton's pipeliner would buffer the step loop's loads in shared memory (242 KB with 3)


def tiling(s: Shapes) -> Tiling:
    """16 rows a step from 64 wide (32 at 32 wide), and 8 warps at 256: a (rows, width) activation is
    then 8 or 16 registers a thread. Up to 64 wide a program is one step (a loop over steps gave 255
    registers and spills at 64 wide, 178 and none without it, before the weights were read at an opaque
    offset: `_RowsAt`); wider, programs loop over four steps, as one program per 16 rows would leave the
    Adam kernel 256 tiles of partial gradients at batch 4,096 (experiments/results/fused_resources.md)."""
    width = max(padded(n) for n in s.actor_hidden + s.critic_hidden)
    rows = max(MIN_DIM, min(ROWS_PER_PROGRAM, 1024 // width))
    return Tiling(rows=rows, program_rows=rows if width <= 64 else ROWS_PER_PROGRAM, chunk=rows,
                  num_warps=max(NUM_WARPS, width // 32), num_stages=1)


def _interpret() -> bool:
    return jax.default_backend() != "gpu"


def _pallas_call(kernel, name: str, num_warps: int = NUM_WARPS, num_stages: int | None = None, **kwargs):
    """pl.pallas_call in the interpreter off the GPU; on it, Triton's lowering (JAX's default GPU
    lowering is Mosaic GPU, which these kernels are not written for). `name` names the kernel in a
    profile and in ptxas' report."""
    if _interpret():
        return pl.pallas_call(kernel, interpret=True, name=name, **kwargs)
    params = pl_triton.CompilerParams(num_warps=num_warps, num_stages=num_stages)
    return pl.pallas_call(kernel, compiler_params=params, name=name, **kwargs)


def _zero(ref, chunk: int):
    """ref[...] = 0, `chunk` rows at a time (a whole 256x256 block of zeros would be 512 registers a thread)."""
    rows, cols = ref.shape
    size = min(chunk, rows)
    for j in range(rows // size):
        ref[pl.ds(j * size, size), :] = jnp.zeros((size, cols), jnp.float32)


class _RowsAt:
    """A 2-D ref read and written with its rows shifted by `zero`, a 0 the kernel loads inside its step
    loop. The weights' addresses are the same at every step: without an offset the compiler cannot see
    through, it computes them all before the loop (LICM), hundreds of 64-bit pointers live across it,
    which ptxas spills (3 KB a thread at 256 wide: experiments/results/fused_resources.md). Indexes
    as the kernels use refs: [...], [rows, cols] with rows `:` or a pl.ds."""

    def __init__(self, ref, zero):
        self.ref, self.zero = ref, zero

    @property
    def shape(self):
        return self.ref.shape

    def _at(self, index):
        rows, cols = (slice(None), slice(None)) if index is Ellipsis else index
        if isinstance(rows, slice):
            assert rows == slice(None), rows
            rows = pl.ds(self.zero, self.ref.shape[0])
        else:
            rows = pl.ds(rows.start + self.zero, rows.size)
        return rows, cols

    def __getitem__(self, index):
        return self.ref[self._at(index)]

    def __setitem__(self, index, value):
        self.ref[self._at(index)] = value


def _gradient_call(body, name: str, rows, columns: dict, params: dict, grad_shapes: dict,
                   row_outputs: tuple[str, ...], tile: int, tiling: Tiling):
    """pallas_call of body(rows, params, grads) -> {name: (rows, 1) row output} over batch tiles of `tile`
    rows of `rows` (the batch packed, see `batch_rows`; body sees `columns` of it by name): every tile sees all of params and sums its partial gradients in its own output block
    (summed over tiles by the Adam kernel: programs run in parallel, none may add into another's
    output). A program walks its tile `tiling.rows` rows at a time, adding each step's gradients.
    Returns ({name: (tiles x rows, cols) partial gradients, tile after tile}, {name: (batch,) row output})."""
    batch = rows.shape[0]
    tiles, step_rows = batch // tile, min(tiling.rows, tile)
    steps = tile // step_rows
    names_in = ["rows", "zero"] + list(params)
    # One 0 (one element: a longer zeros would be an XLA broadcast, an op around the kernel).
    arrays = [rows, jnp.zeros((1,), jnp.int32)] + [params[n] for n in params]
    in_specs = ([pl.BlockSpec((tile, rows.shape[1]), lambda t: (t, 0)), pl.BlockSpec((1,), lambda t: (0,))]
                + [pl.BlockSpec(params[n].shape, lambda t: (0, 0)) for n in params])
    names_out = list(grad_shapes) + list(row_outputs)
    out_shape = ([jax.ShapeDtypeStruct((tiles * grad_shapes[n][0], grad_shapes[n][1]), jnp.float32)
                  for n in grad_shapes] + [jax.ShapeDtypeStruct((batch, 1), jnp.float32) for _ in row_outputs])
    out_specs = ([pl.BlockSpec(grad_shapes[n], lambda t: (t, 0)) for n in grad_shapes]
                 + [pl.BlockSpec((tile, 1), lambda t: (t, 0)) for _ in row_outputs])

    def kernel(*refs):
        refs_in = dict(zip(names_in, refs[:len(names_in)]))
        refs_out = dict(zip(names_out, refs[len(names_in):]))
        grads = {n: refs_out[n] for n in grad_shapes}
        for ref in grads.values():
            _zero(ref, tiling.chunk)

        def step(k, carry):
            at = pl.ds(pl.multiple_of(k * step_rows, step_rows), step_rows)
            zero = pl.multiple_of(refs_in["zero"][0], MIN_DIM)  # 0, loaded in the loop: see _RowsAt
            outs = body({n: refs_in["rows"][at, pl.ds(start, width)] for n, (start, width) in columns.items()},
                        {n: _RowsAt(refs_in[n], zero) for n in params}, {n: _RowsAt(r, zero) for n, r in grads.items()})
            for n in row_outputs:
                refs_out[n][at, :] = outs[n]
            return carry

        lax.fori_loop(0, steps, step, 0)

    outs = _pallas_call(kernel, name=name, num_warps=tiling.num_warps, num_stages=tiling.num_stages,
                        out_shape=out_shape, grid=(tiles,),
                        in_specs=in_specs, out_specs=out_specs)(*arrays)
    grads = dict(zip(grad_shapes, outs))
    return grads, {n: o[:, 0] for n, o in zip(row_outputs, outs[len(grad_shapes):])}


def _refs(refs: dict, prefix: str) -> dict:
    """The refs whose names start with prefix, by the rest of their names."""
    return {n[len(prefix):]: r for n, r in refs.items() if n.startswith(prefix)}


def critic_grads(critic, target_actor, target_critic, rows, columns: dict, s: Shapes, products: Products, tile: int,
                 tiling: Tiling):
    """Partial gradients of mean(w (y - Q)^2) per tile (without the L2 term: the Adam kernel adds
    it), the TD errors y - Q and the targets y, for packed parameters and padded rows."""
    def body(r, p, grads):
        c, ta, tc = _refs(p, "critic."), _refs(p, "target_actor."), _refs(p, "target_critic.")
        next_action, _ = actor_forward(ta, r["next_obs"], s, products)
        next_q, _ = critic_forward(tc, r["next_obs"], next_action, s, products)
        target = r["reward"] + r["bootstrap"] * next_q
        q, cache = critic_forward(c, r["obs"], r["action"], s, products)
        td = target - q
        critic_backward(-2.0 * r["loss_weight"] * td, cache, c, s, products, grads=grads)
        return {"td": td, "target": target}

    params = ({f"critic.{n}": x for n, x in critic.items()} | {f"target_actor.{n}": x for n, x in target_actor.items()}
              | {f"target_critic.{n}": x for n, x in target_critic.items()})
    return _gradient_call(body, "critic_td_grads", rows, columns, params, {n: x.shape for n, x in critic.items()},
                          ("td", "target"), tile, tiling)


def actor_grads(actor, critic, rows, columns: dict, s: Shapes, products: Products, tile: int, tiling: Tiling):
    """Partial gradients of -mean Q(s, mu(s)) per tile and Q(s, mu(s)) per row."""
    def body(r, p, grads):
        a, c = _refs(p, "actor."), _refs(p, "critic.")
        action, actor_cache = actor_forward(a, r["obs"], s, products)
        q, critic_cache = critic_forward(c, r["obs"], action, s, products)
        d_action = critic_backward(-r["row_weight"], critic_cache, c, s, products)
        actor_backward(d_action, actor_cache, a, s, products, grads=grads)
        return {"q": q}

    params = {f"actor.{n}": x for n, x in actor.items()} | {f"critic.{n}": x for n, x in critic.items()}
    return _gradient_call(body, "actor_dpg_grads", rows, columns, params, {n: x.shape for n, x in actor.items()}, ("q",),
                          tile, tiling)


def _adam_layout(params: dict) -> list[tuple[str, int, int]]:
    """(name, rows per program, first program) per packed array: each program of the Adam kernel updates
    about ADAM_BLOCK parameters, a block of whole rows of one array."""
    layout, first = [], 0
    for n, x in params.items():
        rows = min(x.shape[0], max(1, ADAM_BLOCK // x.shape[1]))
        layout.append((n, rows, first))
        first += x.shape[0] // rows
    return layout


def adam_and_soft_update(name: str, params: dict, tile_grads: dict, adam: Adam, target: dict, lr, tau, l2=None):
    """One optax.adam(lr) step (with bias correction) on the gradients the gradient kernel's tiles left
    (`tile_grads[n]`: the tiles' partials stacked on rows), plus l2 * W on every Dense kernel (the w*
    arrays) when l2 is given, then target + tau (new params - target): one kernel over packed arrays,
    which sums the partials itself. Padding stays 0 (a zero gradient moves nothing). Returns
    (params, Adam, target, sum(W^2) / 2 over the Dense kernels of `params` (as the XLA update's kernel_l2) or None
    without l2)."""
    names, layout = list(params), _adam_layout(params)
    tiles = tile_grads[names[0]].shape[0] // params[names[0]].shape[0]
    programs = sum(params[n].shape[0] // rows for n, rows, _ in layout)
    count = adam.count
    count_inc = jnp.where(count < INT32_MAX, count + 1, INT32_MAX).astype(count.dtype)  # optax's safe increment
    # Bias corrections as optax computes them: 1 - b^t with t the step's count, counted from 1.
    scalars = jnp.stack([lr, 1 - ADAM_B1 ** count_inc, 1 - ADAM_B2 ** count_inc, tau,
                         0.0 if l2 is None else l2, 0.0, 0.0, 0.0]).astype(jnp.float32)
    k = len(names)

    def kernel(scalars_ref, *refs):
        p_in, g_in, mu_in, nu_in, t_in, p_out, mu_out, nu_out, t_out = (refs[i * k:(i + 1) * k] for i in range(9))
        l2_out = refs[9 * k] if l2 is not None else None  # each program's part of sum(W^2) / 2
        lr, bias_correction_1, bias_correction_2, tau, l2_scale = (scalars_ref[j] for j in range(5))
        program = pl.program_id(0)
        for j, (n, rows, first) in enumerate(layout):
            height, width = params[n].shape

            @pl.when((program >= first) & (program < first + height // rows))
            def _(j=j, n=n, rows=rows, first=first, height=height, width=width):
                start = pl.multiple_of((program - first) * rows, rows)
                at = pl.ds(start, rows)

                def add_tile(t, g):
                    return g + g_in[j][pl.ds(pl.multiple_of(t * height + start, rows), rows), :]

                g = lax.fori_loop(0, tiles, add_tile, jnp.zeros((rows, width), jnp.float32))
                p = p_in[j][at, :]
                if l2 is not None:
                    kernel_l2 = jnp.sum(p * p, keepdims=True) / 2 if n.startswith("w") else jnp.zeros((1, 1))
                    l2_out[pl.ds(program, 1), :] = kernel_l2
                if l2 is not None and n.startswith("w"):
                    g = g + l2_scale * p
                mu = (1 - ADAM_B1) * g + ADAM_B1 * mu_in[j][at, :]
                nu = (1 - ADAM_B2) * (g * g) + ADAM_B2 * nu_in[j][at, :]
                step = (mu / bias_correction_1) / (jnp.sqrt(nu / bias_correction_2) + ADAM_EPS)
                new_p = p + (-lr) * step
                p_out[j][at, :] = new_p
                mu_out[j][at, :] = mu
                nu_out[j][at, :] = nu
                t_out[j][at, :] = t_in[j][at, :] + tau * (new_p - t_in[j][at, :])

    arrays = [params, tile_grads, adam.mu, adam.nu, target]
    whole = lambda x: pl.BlockSpec(x.shape, lambda b: (0, 0))  # noqa: E731  the kernel indexes its blocks itself
    in_specs = [pl.BlockSpec((8,), lambda b: (0,))] + [whole(tree[n]) for tree in arrays for n in names]
    out_shape = [jax.ShapeDtypeStruct(params[n].shape, jnp.float32) for _ in range(4) for n in names]
    out_shape += [jax.ShapeDtypeStruct((programs, 1), jnp.float32)] if l2 is not None else []
    outs = _pallas_call(kernel, name=name, out_shape=out_shape, grid=(programs,), in_specs=in_specs,
                        out_specs=[whole(o) for o in out_shape])(scalars, *[tree[n] for tree in arrays for n in names])
    new_params, mu, nu, new_target = ({n: o for n, o in zip(names, outs[i * k:(i + 1) * k])} for i in range(4))
    return new_params, Adam(count_inc, mu, nu), new_target, (jnp.sum(outs[4 * k]) if l2 is not None else None)

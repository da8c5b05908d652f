"""The networks' maths inside the fused kernels: forward and backward passes, written out by hand.

Pallas has no autodiff inside a kernel, so each layer's backward pass is written here, for
`networks.Actor` and `networks.Critic`: Dense -> LayerNorm (optional) -> ReLU hidden layers, the
actor's tanh output, the critic's Dense(1), the action joining the critic at hidden layer
`critic_action_layer`. `p` maps a packed parameter's name (layout.pack) to its ref and `grads` (where
given) a parameter's name to the ref its gradient is added to. Weights are read Tiling.chunk rows or
columns at a time: Triton stages a product's right operand in shared memory, and a whole 256x256
float32 weight (256 KiB) is more than a Hopper SM has (228 KiB). Zero padding is exact: padded weights
are 0, so padded features are 0 and get zero gradients; LayerNorm counts only the real features.
"""
from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
from jax import lax
from jax.experimental import pallas as pl

from pddpg_jax.experimental.fused.layout import Shapes

LAYER_NORM_EPS = 1e-6  # flax.linen.LayerNorm's default

class Products(NamedTuple):
    """How the kernels multiply: the dot precision (PRECISIONS) and Tiling.chunk."""
    precision: Any
    chunk: int


def _dot(a, b, products):        # a @ b
    return lax.dot_general(a, b, (((1,), (0,)), ((), ())),
                           precision=products.precision, preferred_element_type=jnp.float32)


def _dot_tn(a, b, products):     # a.T @ b
    return lax.dot_general(a, b, (((0,), (0,)), ((), ())),
                           precision=products.precision, preferred_element_type=jnp.float32)


def _dot_nt(a, b, products):     # a @ b.T
    return lax.dot_general(a, b, (((1,), (1,)), ((), ())),
                           precision=products.precision, preferred_element_type=jnp.float32)


def _column_chunks(x, chunk: int, first: int = 0):
    """(j, x's j-th chunk of `chunk` columns) for each chunk, in order, split in halves lazily: a
    half is split only when the chunks before it have been used. A product's left operand sits in
    every warp whole (16 rows x 256 is 128 registers a thread), so the split must not make all the
    chunks at once: each is made just before its product (experiments/results/fused_resources.md)."""
    width = x.shape[1]
    size = min(chunk, width)
    if width == size:
        yield first // size, x
        return
    left, right = lax.split(x, [width // 2] * 2, axis=1)
    yield from _column_chunks(left, chunk, first)
    yield from _column_chunks(right, chunk, first + width // 2)


def _matmul(x, w_ref, products):
    """x @ W: the sum over chunks j of x[:, j] @ W[j, :]."""
    out = None
    for j, part in _column_chunks(x, products.chunk):
        size = part.shape[1]
        y = _dot(part, w_ref[pl.ds(j * size, size), :], products)
        out = y if out is None else out + y
    return out


def _matmul_transposed(dz, w_ref, products):
    """dz @ W.T, the gradient flowing back through W: the sum over chunks j of dz[:, j] @ W[:, j].T."""
    out = None
    for j, part in _column_chunks(dz, products.chunk):
        size = part.shape[1]
        y = _dot_nt(part, w_ref[:, pl.ds(j * size, size)], products)
        out = y if out is None else out + y
    return out


def _store_weight_grad(grad_ref, x, dz, products):
    """x.T @ dz, W's gradient, added (see `_gradient_call`) a chunk of rows at a time."""
    for j, part in _column_chunks(x, products.chunk):
        size = part.shape[1]
        grad_ref[pl.ds(j * size, size), :] += _dot_tn(part, dz, products)


def _row_sum(x):
    return jnp.sum(x, axis=1, keepdims=True)


def _column_sum(x):
    return jnp.sum(x, axis=0, keepdims=True)


def _feature_mask(width: int, size: int):
    """1 on the real features of a padded hidden layer, 0 on the padding (None: nothing padded)."""
    if width == size:
        return None
    return (lax.broadcasted_iota(jnp.int32, (1, width), 1) < size).astype(jnp.float32)


class Cache(NamedTuple):
    """What a hidden layer's backward pass keeps from its forward pass: LayerNorm's normalised value and
    1 / std per row (without LayerNorm, the layer's pre-activation). Nothing else: its ReLU's input, its
    output (the next layer's input) are recomputed from these (an FMA and a max), so that fewer
    (rows, width) arrays stay live through the backward pass (registers: experiments/results/fused_resources.md)."""
    kept: jax.Array            # LayerNorm's (z - mean) / std, or z without LayerNorm
    rstd: jax.Array | None     # 1 / std, per row (None without LayerNorm)


def _pre_relu(cache: Cache, p, i: int, layer_norm: bool):
    """Hidden layer i's value before its ReLU."""
    return cache.kept * p[f"g{i}"][...] + p[f"s{i}"][...] if layer_norm else cache.kept


def hidden_output(cache: Cache, p, i: int, layer_norm: bool):
    """Hidden layer i's output, relu(LayerNorm(z)), from its cache."""
    return jnp.maximum(_pre_relu(cache, p, i, layer_norm), 0.0)


def hidden_forward(inputs, p, i: int, size: int, layer_norm: bool, products):
    """relu(LayerNorm(sum_j x_j @ W_j + b)) of hidden layer i, whose real width is `size`, given
    inputs ((x_j, W_j's name), ...); and its Cache."""
    z = None
    for x, w in inputs:
        z = _matmul(x, p[w], products) if z is None else z + _matmul(x, p[w], products)
    z = z + p[f"b{i}"][...]
    if not layer_norm:
        cache = Cache(z, None)
    else:
        mask = _feature_mask(z.shape[1], size)
        centred = z - _row_sum(z) / size  # padded features of z are 0: the sum is the real features'
        if mask is not None:
            centred = centred * mask
        rstd = lax.rsqrt(_row_sum(centred * centred) / size + LAYER_NORM_EPS)
        cache = Cache(centred * rstd, rstd)
    return hidden_output(cache, p, i, layer_norm), cache


def hidden_backward(dh, inputs, cache: Cache, p, i: int, size: int, layer_norm: bool, products, grads,
                    input_grads: tuple[str, ...]):
    """Adds hidden layer i's parameter gradients to `grads` (unless None), given the gradient `dh`
    of its output and its inputs ((x_j, W_j's name), ...: only their names are read if grads is None);
    returns {weight name: gradient of that weight's input x} for `input_grads`."""
    dy = jnp.where(_pre_relu(cache, p, i, layer_norm) > 0, dh, 0.0)  # jax.nn.relu's derivative: 0 at 0
    if layer_norm:
        n = cache.kept
        if grads is not None:
            grads[f"g{i}"][...] += _column_sum(dy * n)
            grads[f"s{i}"][...] += _column_sum(dy)
        dn = dy * p[f"g{i}"][...]
        dz = cache.rstd * (dn - _row_sum(dn) / size - n * (_row_sum(dn * n) / size))
        mask = _feature_mask(dz.shape[1], size)
        if mask is not None:
            dz = dz * mask
    else:
        dz = dy
    if grads is not None:
        grads[f"b{i}"][...] += _column_sum(dz)
        for x, w in inputs:
            _store_weight_grad(grads[w], x, dz, products)
    return {w: _matmul_transposed(dz, p[w], products) for w in input_grads}


def _layer_inputs(x, i: int, action=None):
    """Hidden layer i's inputs ((x, W's name), ...): the layer below's output (the network's input at
    i = 0) and, at the critic's action layer, the action."""
    return [(x, f"w{i}")] + ([(action, f"wa{i}")] if action is not None else [])


def _input_of(i: int, first, caches, p, layer_norm: bool):
    """Hidden layer i's input: the network's input `first` at i = 0, else layer i - 1's output, recomputed."""
    return first if i == 0 else hidden_output(caches[i - 1], p, i - 1, layer_norm)


def actor_forward(p, obs, s: Shapes, products):
    """mu(s), shape (rows, padded action), and the backward pass's cache."""
    x, caches = obs, []
    for i, size in enumerate(s.actor_hidden):
        x, cache = hidden_forward(_layer_inputs(x, i), p, i, size, s.layer_norm, products)
        caches.append(cache)
    action = jnp.tanh(_matmul(x, p["w_out"], products) + p["b_out"][...])  # padded actions: tanh(0) = 0
    return action, (obs, caches, action)


def actor_backward(d_action, cache, p, s: Shapes, products, grads):
    """Adds the actor's parameter gradients to `grads`, given d loss / d mu(s)."""
    obs, caches, action = cache
    last = len(s.actor_hidden)
    d_pre = d_action * (1.0 - action * action)
    _store_weight_grad(grads["w_out"], _input_of(last, obs, caches, p, s.layer_norm), d_pre, products)
    grads["b_out"][...] += _column_sum(d_pre)
    dh = _matmul_transposed(d_pre, p["w_out"], products)
    for i in reversed(range(last)):
        w = f"w{i}"
        inputs = _layer_inputs(_input_of(i, obs, caches, p, s.layer_norm), i)
        dx = hidden_backward(dh, inputs, caches[i], p, i, s.actor_hidden[i], s.layer_norm, products, grads,
                             input_grads=(w,) if i else ())
        dh = dx.get(w)


def critic_forward(p, obs, action, s: Shapes, products):
    """Q(s, a), shape (rows, 1), and the backward pass's cache. The critic's Dense(1) is a row
    (1, hidden) and a row sum: a matrix product one wide is below what Triton multiplies."""
    x, caches = obs, []
    for i, size in enumerate(s.critic_hidden):
        inputs = _layer_inputs(x, i, action if i == s.action_layer else None)
        x, cache = hidden_forward(inputs, p, i, size, s.layer_norm, products)
        caches.append(cache)
    q = _row_sum(x * p["w_out"][...]) + p["b_out"][...]
    return q, (obs, action, caches)


def critic_backward(dq, cache, p, s: Shapes, products, grads=None):
    """Given d loss / dQ (rows, 1): adds the critic's parameter gradients to `grads` (unless
    None) and returns d loss / d action (rows, padded action)."""
    obs, action, caches = cache
    last, k = len(s.critic_hidden), s.action_layer
    if grads is not None:
        grads["w_out"][...] += _column_sum(dq * _input_of(last, obs, caches, p, s.layer_norm))
        grads["b_out"][...] += _column_sum(dq)
    dh = dq * p["w_out"][...]
    for i in reversed(range(last)):
        wanted = (f"w{i}",) if i > 0 and (grads is not None or i > k) else ()
        wanted += (f"wa{i}",) if i == k else ()
        # Without grads the inputs' values are not read (only their names): nothing is recomputed.
        x = _input_of(i, obs, caches, p, s.layer_norm) if grads is not None else None
        inputs = _layer_inputs(x, i, action if i == k else None)
        dx = hidden_backward(dh, inputs, caches[i], p, i, s.critic_hidden[i], s.layer_norm, products, grads, wanted)
        if i == k:
            d_action = dx[f"wa{i}"]
            if grads is None:  # the layers below the action's do not depend on it
                return d_action
        dh = dx.get(f"w{i}")
    return d_action

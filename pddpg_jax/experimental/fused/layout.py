"""The fused learner's layout: flax trees <-> the kernels' packed, zero-padded 2-D arrays.

Triton wants every array a power of two and matrix products >= 16 on each side, so features (obs
17 -> 32, actions 6 -> 16, hidden sizes) and the batch are zero-padded. The fused learner keeps its
state packed between updates (`PackedAgent`); its flax trees are views made when asked for (acting,
evaluation, checkpoints).
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import optax
from flax import struct
from jax.experimental import pallas as pl

from pddpg_jax.agent_state import AgentState

MIN_DIM = 16  # Triton's smallest matrix-product side


def padded(n: int) -> int:
    """What Triton can hold: a power of two, at least MIN_DIM."""
    return max(MIN_DIM, pl.next_power_of_2(n))


class Shapes(NamedTuple):
    """The static shapes of both networks (their real sizes; `padded` gives the kernels')."""
    obs: int
    action: int
    actor_hidden: tuple[int, ...]
    critic_hidden: tuple[int, ...]
    action_layer: int
    layer_norm: bool


def shapes_of(cfg, obs_size: int, action_size: int) -> Shapes:
    a = cfg.agent
    return Shapes(obs_size, action_size, tuple(a.actor_hidden), tuple(a.critic_hidden), a.critic_action_layer,
                  a.layer_norm)



class Adam(NamedTuple):
    """optax.adam's state (its ScaleByAdamState) over packed arrays."""
    count: jax.Array
    mu: dict
    nu: dict



def _pad2(x, rows: int, cols: int):
    """x as a 2-D array (a vector as one row) zero-padded to (rows, cols)."""
    x = x.reshape(1, -1) if x.ndim == 1 else x
    if x.shape == (rows, cols):
        return x
    return jnp.pad(x, ((0, rows - x.shape[0]), (0, cols - x.shape[1])))


def _layer_params(tree, i: int, s: Shapes, critic: bool):
    """(Dense, LayerNorm or None) parameters of hidden layer i in a flax tree: the critic keeps
    the layers before the action's in MLP_0 and the rest in MLP_1."""
    k = s.action_layer if critic else 0
    mlp, j = ("MLP_1", i - k) if k and i >= k else ("MLP_0", i)
    return tree[mlp][f"Dense_{j}"], tree[mlp].get(f"LayerNorm_{j}")


def _hidden_inputs(s: Shapes, critic: bool):
    hidden = s.critic_hidden if critic else s.actor_hidden
    return hidden, (s.obs,) + hidden[:-1]


def pack(params, s: Shapes, critic: bool) -> dict:
    """{name: padded 2-D array}: w{i}, b{i} (and g{i}, s{i}: LayerNorm's scale and bias) per hidden
    layer, wa{k}: the rows of the critic's layer k that the action multiplies, w_out, b_out."""
    tree = params["params"]
    hidden, fan_in = _hidden_inputs(s, critic)
    out = {}
    for i, (size, inp) in enumerate(zip(hidden, fan_in)):
        dense, norm = _layer_params(tree, i, s, critic)
        kernel, width = dense["kernel"], padded(size)
        out[f"w{i}"] = _pad2(kernel[:inp], padded(inp), width)
        if critic and i == s.action_layer:
            out[f"wa{i}"] = _pad2(kernel[inp:], padded(s.action), width)
        out[f"b{i}"] = _pad2(dense["bias"], 1, width)
        if s.layer_norm:
            out[f"g{i}"] = _pad2(norm["scale"], 1, width)
            out[f"s{i}"] = _pad2(norm["bias"], 1, width)
    last = tree["Dense_0"]
    if critic:
        out["w_out"] = _pad2(last["kernel"][:, 0], 1, padded(hidden[-1]))
        out["b_out"] = last["bias"].reshape(1, 1)
    else:
        out["w_out"] = _pad2(last["kernel"], padded(hidden[-1]), padded(s.action))
        out["b_out"] = _pad2(last["bias"], 1, padded(s.action))
    return out


def unpack(packed: dict, s: Shapes, critic: bool):
    """The flax tree of packed arrays with a leading axis (the batch tiles' partial gradients)."""
    hidden, fan_in = _hidden_inputs(s, critic)
    tree: dict = {}
    k = s.action_layer if critic else 0
    for i, (size, inp) in enumerate(zip(hidden, fan_in)):
        kernel = packed[f"w{i}"][:, :inp, :size]
        if critic and i == s.action_layer:
            kernel = jnp.concatenate([kernel, packed[f"wa{i}"][:, :s.action, :size]], axis=1)
        mlp, j = ("MLP_1", i - k) if k and i >= k else ("MLP_0", i)
        layers = tree.setdefault(mlp, {})
        layers[f"Dense_{j}"] = {"kernel": kernel, "bias": packed[f"b{i}"][:, 0, :size]}
        if s.layer_norm:
            layers[f"LayerNorm_{j}"] = {"scale": packed[f"g{i}"][:, 0, :size], "bias": packed[f"s{i}"][:, 0, :size]}
    if critic:
        tree["Dense_0"] = {"kernel": packed["w_out"][:, 0, :hidden[-1], None], "bias": packed["b_out"][:, 0, :1]}
    else:
        tree["Dense_0"] = {"kernel": packed["w_out"][:, :hidden[-1], :s.action],
                           "bias": packed["b_out"][:, 0, :s.action]}
    return {"params": tree}


def _over_runs(fn, runs_axes: int):
    """fn mapped over `runs_axes` leading axes (vmapped runs: a sweep's or the paper grid's state)."""
    for _ in range(runs_axes):
        fn = jax.vmap(fn)
    return fn


def _one(packed: dict, s: Shapes, critic: bool):
    """The flax tree of one packed network (unpack without the tile axis)."""
    def one(p):
        return jax.tree.map(lambda x: x[0], unpack({n: x[None] for n, x in p.items()}, s, critic))
    return _over_runs(one, packed["w0"].ndim - 2)(packed)


def _opt_state(adam: Adam, s: Shapes, critic: bool):
    """optax.adam's state of a network, (ScaleByAdamState, EmptyState), from packed moments."""
    return (optax.ScaleByAdamState(count=adam.count, mu=_one(adam.mu, s, critic), nu=_one(adam.nu, s, critic)),
            optax.EmptyState())


@struct.dataclass
class PackedAgent:
    """The fused learner's state between updates: every network, and Adam's moments, as the kernels'
    packed, padded arrays (`pack`), so an update is its kernels and little else. It reads like an
    AgentState: .actor, .critic, .target_actor, .target_critic, .actor_opt and .critic_opt are the flax
    trees (and optax states), unpacked when asked for; `agent_state()` is the whole AgentState."""
    packed_actor: dict
    packed_critic: dict
    packed_target_actor: dict
    packed_target_critic: dict
    actor_adam: Adam
    critic_adam: Adam
    shapes: Shapes = struct.field(pytree_node=False)

    @property
    def actor(self):
        return _one(self.packed_actor, self.shapes, critic=False)

    @property
    def critic(self):
        return _one(self.packed_critic, self.shapes, critic=True)

    @property
    def target_actor(self):
        return _one(self.packed_target_actor, self.shapes, critic=False)

    @property
    def target_critic(self):
        return _one(self.packed_target_critic, self.shapes, critic=True)

    @property
    def actor_opt(self):
        return _opt_state(self.actor_adam, self.shapes, critic=False)

    @property
    def critic_opt(self):
        return _opt_state(self.critic_adam, self.shapes, critic=True)

    def agent_state(self) -> AgentState:
        return AgentState(self.actor, self.critic, self.target_actor, self.target_critic, self.actor_opt,
                          self.critic_opt)


def pack_agent(agent, s: Shapes) -> PackedAgent:
    """An AgentState (optax.adam's optimiser states; vmapped runs too) as a PackedAgent."""
    def adam(opt_state, critic: bool):
        state = opt_state[0]  # (ScaleByAdamState, EmptyState): the moments live in the first
        return Adam(state.count, pack(state.mu, s, critic), pack(state.nu, s, critic))

    def one(agent):
        return PackedAgent(pack(agent.actor, s, critic=False), pack(agent.critic, s, critic=True),
                           pack(agent.target_actor, s, critic=False), pack(agent.target_critic, s, critic=True),
                           adam(agent.actor_opt, critic=False), adam(agent.critic_opt, critic=True), s)
    return _over_runs(one, agent.actor["params"]["Dense_0"]["bias"].ndim - 1)(agent)


def batch_rows(batch: dict, weights, hp, s: Shapes, rows_padded: int):
    """(rows, columns): the batch as the gradient kernels read it, one zero-padded (rows_padded, power
    of two) array (one XLA fusion builds it), and {name: (first column, width)} of its parts."""
    size = batch["obs"].shape[0]
    discount = jnp.broadcast_to(batch.get("discount", hp.gamma), (size,))
    parts = {  # widths padded as the networks' inputs
        "obs": (batch["obs"], padded(s.obs)), "next_obs": (batch["next_obs"], padded(s.obs)),
        "action": (batch["action"], padded(s.action)),
        "reward": (hp.reward_scale * batch["reward"], 1),
        "bootstrap": (discount * (1.0 - batch["terminated"]), 1),  # through truncation, not termination
        "loss_weight": (weights / size, 1),                        # padded rows weigh 0
        "row_weight": (jnp.full((size,), 1.0 / size), 1)}
    columns, blocks, start = {}, [], 0
    for n, (x, width) in parts.items():
        x = x.reshape(size, -1)
        columns[n] = (start, width)
        blocks.append(jnp.pad(x, ((0, 0), (0, width - x.shape[1]))))
        start += width
    rows = jnp.concatenate(blocks, axis=1)
    return jnp.pad(rows, ((0, rows_padded - size), (0, pl.next_power_of_2(start) - start))), columns

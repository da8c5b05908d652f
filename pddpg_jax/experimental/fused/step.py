"""One fused DDPG step: `agent.update`'s step (see there) as the four kernels (kernels.py) and a few
XLA ops around them: the batch padded into one array, Adam's scalars, the metrics
(experiments/results/fused_resources.md counts them). tests/test_fused.py holds it to the XLA step.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import lax
from jax.experimental import pallas as pl

from pddpg_jax.config import ConfigError
from pddpg_jax.experimental.fused.kernels import actor_grads, adam_and_soft_update, critic_grads, tiling
from pddpg_jax.experimental.fused.layout import MIN_DIM, PackedAgent, batch_rows, pack_agent, padded, shapes_of
from pddpg_jax.experimental.fused.maths import Products

# agent.matmul_precision -> the kernels' dot precision (Pallas' Triton lowering: None and HIGH are TF32,
# HIGHEST is IEEE float32, the BF16 preset casts both operands to bfloat16 and accumulates in float32).
PRECISIONS = {"default": None, "float32": lax.Precision.HIGHEST, "tensorfloat32": lax.Precision.HIGH,
              "bfloat16": lax.DotAlgorithmPreset.BF16_BF16_F32}
# Hidden layers pad to a power of two; a padded 512 stages weight slices of 256 KB, more than a Hopper
# block's 227 KB of shared memory (issue 31).
MAX_WIDTH = 256


def refusal(agent_cfg) -> str | None:
    """Why the fused step cannot run this agent config ("does not support ..."), or None."""
    a = agent_cfg
    unsupported = {"agent.clipped_double_q": a.clipped_double_q, "agent.n_step": a.n_step != 1,
                   "agent.max_grad_norm": a.max_grad_norm > 0, "agent.activation": a.activation != "relu"}
    for path, used in unsupported.items():
        if used:
            return f"does not support {path}={getattr(a, path.split('.')[1])!r}"
    for path, sizes in (("agent.actor_hidden", a.actor_hidden), ("agent.critic_hidden", a.critic_hidden)):
        wide = max(padded(n) for n in sizes)
        if wide > MAX_WIDTH:
            return (f"does not support {path}={list(sizes)}: it pads to {wide} features, whose kernels need more "
                    f"shared memory than a GPU block has (227 KB); at most {MAX_WIDTH} after padding")
    return None


def check_supported(cfg) -> None:
    """Raises ConfigError naming the first agent field the fused step does not implement."""
    why = refusal(cfg.agent)
    if why is not None:
        raise ConfigError(f"the fused learner {why} (use the default learner)")


def update(agent, batch: dict, weights, cfg, hp, rows_per_program: int | None = None):
    """agent.update's step on an AgentState (packed for the step, unpacked after): the same inputs and
    outputs, for comparing the two. A run keeps its state packed: `update_packed`."""
    check_supported(cfg)
    s = shapes_of(cfg, batch["obs"].shape[-1], batch["action"].shape[-1])
    packed, td_abs, metrics = update_packed(pack_agent(agent, s), batch, weights, cfg, hp, rows_per_program)
    return packed.agent_state(), td_abs, metrics


def update_packed(agent: PackedAgent, batch: dict, weights, cfg, hp, rows_per_program: int | None = None):
    """One fused update of a PackedAgent: the batch's padding, four kernels, the metrics.
    rows_per_program: batch rows per gradient program (None: Tiling.program_rows)."""
    tiles_of = tiling(agent.shapes)
    rows_per_program = tiles_of.program_rows if rows_per_program is None else rows_per_program
    if rows_per_program < MIN_DIM or rows_per_program != pl.next_power_of_2(rows_per_program):
        raise ValueError(f"rows_per_program={rows_per_program} must be a power of two >= {MIN_DIM}")
    s = agent.shapes
    products = Products(PRECISIONS[cfg.agent.matmul_precision], tiles_of.chunk)
    size = batch["obs"].shape[0]
    tile = min(rows_per_program, padded(size))
    rows_padded = tile * pl.next_power_of_2(-(-size // tile))  # a power-of-two count of tiles

    rows, columns = batch_rows(batch, weights, hp, s, rows_padded)

    with jax.named_scope("critic_step"):  # the scopes label the kernels in a profile, as agent.update's
        grads, outs = critic_grads(agent.packed_critic, agent.packed_target_actor, agent.packed_target_critic,
                                   rows, columns, s, products, tile, tiles_of)
        td, target = outs["td"][:size], outs["target"][:size]
        critic, critic_adam, target_critic, critic_kernel_l2 = adam_and_soft_update(
            "critic_adam_soft_update", agent.packed_critic, grads, agent.critic_adam, agent.packed_target_critic,
            hp.critic_lr, hp.tau, l2=hp.critic_l2)

    with jax.named_scope("actor_step"):
        climbed = critic if cfg.agent.actor_after_critic else agent.packed_critic
        grads, outs = actor_grads(agent.packed_actor, climbed, rows, columns, s, products, tile, tiles_of)
        actor, actor_adam, target_actor, _ = adam_and_soft_update(
            "actor_adam_soft_update", agent.packed_actor, grads, agent.actor_adam, agent.packed_target_actor,
            hp.actor_lr, hp.tau)

    new_agent = PackedAgent(actor, critic, target_actor, target_critic, actor_adam, critic_adam, s)
    td_abs = jnp.abs(td)
    critic_loss = jnp.sum(weights / size * jnp.square(td)) + hp.critic_l2 * critic_kernel_l2
    metrics = {"critic_loss": critic_loss, "actor_loss": -jnp.mean(outs["q"][:size]),
               "td_abs": jnp.mean(td_abs), "q": jnp.mean(target)}
    return new_agent, td_abs, metrics

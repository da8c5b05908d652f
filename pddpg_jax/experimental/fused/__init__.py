"""The fused learner: the DDPG update in four Pallas kernels (issues 23, 31), opt-in.

    from pddpg_jax.experimental import fused
    trainer = pj.make_trainer(cfg, learner=fused.learner)

An XLA update at the project's shapes is ~140 tiny kernels run back to back; its arithmetic is
microseconds. Here one step is four kernels (kernels.py) and a few XLA ops around them. Measured on
an H200 it took 1.49x and 1.54x XLA's time at the two shapes experiments/bench_fused.py times
(experiments/results/fused.md), so the core does not use it; it stays the tested alternative.

  maths.py    the networks' forward and backward passes inside a kernel (written out: no autodiff there)
  layout.py   flax trees <-> the kernels' packed, zero-padded arrays; PackedAgent, the learner's state
  kernels.py  the four kernels and how their programs walk the batch
  step.py     one update: the batch packed, the four kernels, the metrics; what it cannot run (`refusal`)

The learner keeps its state packed between updates (`PackedAgent`) and gives the AgentState view to
acting, evaluation and checkpoints, so a checkpoint of a fused run holds what an XLA run's holds.
Configs the kernels do not implement (clipped double Q, n-step, gradient clipping, activations other
than ReLU, hidden layers padding past 256) are refused when the learner is built.
"""
from __future__ import annotations

from pddpg_jax import agent
from pddpg_jax.experimental.fused.layout import PackedAgent, Shapes, pack_agent, padded, shapes_of
from pddpg_jax.experimental.fused.step import check_supported, refusal, update, update_packed

__all__ = ["learner", "PackedAgent", "Shapes", "pack_agent", "padded", "shapes_of", "check_supported", "refusal",
           "update", "update_packed"]


def learner(cfg, nets, obs_size: int, action_size: int, rows_per_program: int | None = None) -> agent.Learner:
    """The fused learner (agent.Learner) of `cfg`'s agent; ConfigError if the kernels do not implement it.
    rows_per_program: batch rows per gradient program (None: by width, kernels.tiling)."""
    check_supported(cfg)
    shapes = shapes_of(cfg, obs_size, action_size)
    xla = agent.learner(cfg, nets, obs_size, action_size)  # the same initial agent, packed
    return agent.Learner(
        init=lambda key, hp: pack_agent(xla.init(key, hp), shapes),
        update=lambda state, batch, weights, hp: update_packed(state, batch, weights, cfg, hp, rows_per_program),
        agent_state=PackedAgent.agent_state,
        from_agent_state=lambda agent_state: pack_agent(agent_state, shapes))

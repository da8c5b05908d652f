"""The learner's state: actor, critic, their targets and their optimisers' states, as flax trees.

Its own module because every learner reads or makes one: `agent.learner` keeps it as its state; another
learner may keep its own layout and give this one (agent.Learner.agent_state) to acting, evaluation and
checkpoints.
"""
from __future__ import annotations

from typing import Any

from flax import struct


@struct.dataclass
class AgentState:
    actor: Any
    critic: Any
    target_actor: Any
    target_critic: Any
    actor_opt: Any
    critic_opt: Any

"""DDPG losses and one pure update step: critic (IS-weighted TD), actor (DPG), soft targets; and the
learner component the trainer builds with.

A learner is a component, like a replay buffer or an exploration (`Learner`: a NamedTuple of pure
functions over its own state pytree), so the training loop names no implementation; `learner` is the
core's, XLA's kernels for `update` below. Another (e.g. pddpg_jax.experimental.fused) is passed to
`train.make_trainer(cfg, learner=...)`.

Everything here is a pure function of pytrees; observations arrive as the networks' inputs
(already normalised by the caller, `networks.Policy.normalize`). The optimisers are rebuilt from
the traced learning rates on every call (they hold no state of their own), so learning rates can
differ between vmapped runs of one compiled program.
"""
from __future__ import annotations

from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import optax

from pddpg_jax.agent_state import AgentState
from pddpg_jax.config import MATMUL_PRECISIONS, Config, Hyperparams
from pddpg_jax.networks import Networks, TwinCritic


class Learner(NamedTuple):
    """The learner as pure functions of its own state (`batch` holds the networks' inputs, `weights` the
    IS weights; hp: the run's Hyperparams):

    init(key, hp) -> state
    update(state, batch, weights, hp) -> (state, |TD error| per item, {name: scalar metric})
    agent_state(state) -> AgentState        (the flax trees: what acting, evaluation and checkpoints read)
    from_agent_state(AgentState) -> state   (a checkpoint's AgentState back as this learner's state)
    """
    init: Callable
    update: Callable
    agent_state: Callable
    from_agent_state: Callable


def learner(cfg: Config, nets: Networks, obs_size: int, action_size: int) -> Learner:
    """The core's learner: `update` below, on an AgentState (its own state, so the views are identities)."""
    same = lambda agent_state: agent_state  # noqa: E731
    return Learner(init=lambda key, hp: init(key, cfg, hp, nets, obs_size, action_size),
                   update=lambda agent_state, batch, weights, hp: update(agent_state, batch, weights, cfg, hp, nets),
                   agent_state=same, from_agent_state=same)


def optimizers(cfg: Config, hp: Hyperparams) -> tuple[optax.GradientTransformation, optax.GradientTransformation]:
    def adam(lr):
        tx = optax.adam(lr)
        return optax.chain(optax.clip_by_global_norm(cfg.agent.max_grad_norm), tx) if cfg.agent.max_grad_norm else tx
    return adam(hp.actor_lr), adam(hp.critic_lr)


def init(key, cfg: Config, hp: Hyperparams, nets: Networks, obs_size: int, action_size: int) -> AgentState:
    k_actor, k_critic = jax.random.split(key)
    obs, act = jnp.zeros((1, obs_size)), jnp.zeros((1, action_size))
    actor = nets.actor.init(k_actor, obs)
    critic = nets.critic.init(k_critic, obs, act)
    actor_tx, critic_tx = optimizers(cfg, hp)
    return AgentState(actor, critic, actor, critic, actor_tx.init(actor), critic_tx.init(critic))


def q_values(nets: Networks, critic_params, obs, action):
    """Every critic's Q(s, a), shape (batch, critics): one column, or two with clipped double Q."""
    q = nets.critic.apply(critic_params, obs, action)
    return q if isinstance(nets.critic, TwinCritic) else q[..., None]


def td_target(nets: Networks, target_actor, target_critic, reward, next_obs, terminated, gamma):
    """y = r + gamma (1 - terminated) Q'(s', mu'(s')) (the smaller of the target critics' Q' with
    clipped double Q): bootstraps through truncation, not termination."""
    next_q = jnp.min(q_values(nets, target_critic, next_obs, nets.actor.apply(target_actor, next_obs)), axis=-1)
    return reward + gamma * (1.0 - terminated) * next_q


def kernel_l2(params):
    """sum(W^2) / 2 over every Dense kernel (biases and LayerNorm excluded): TensorFlow's
    l2_regularizer without its scale, on the variables baselines' DDPG regularises (ddpg.py:
    critic variables with 'kernel' and without 'output' in their name; models.py names no layer
    'output', so every critic kernel)."""
    leaves = jax.tree_util.tree_leaves_with_path(params)
    return sum(jnp.sum(jnp.square(x)) for path, x in leaves if "kernel" in jax.tree_util.keystr(path)) / 2


def critic_loss(critic_params, nets: Networks, obs, action, target, weights, l2):
    """mean(w * (y - Q)^2) (summed over the critics) + l2 * sum(W^2) / 2; also returns the TD
    errors, shape (batch, critics), for the new priorities."""
    td = target[:, None] - q_values(nets, critic_params, obs, action)
    return jnp.sum(jnp.mean(weights[:, None] * jnp.square(td), axis=0)) + l2 * kernel_l2(critic_params), td


def actor_loss(actor_params, critic_params, nets: Networks, obs):
    """-mean Q(s, mu(s)) of the (first) critic."""
    return -jnp.mean(q_values(nets, critic_params, obs, nets.actor.apply(actor_params, obs))[:, 0])


def soft_update(target, online, tau):
    return jax.tree.map(lambda t, o: t + tau * (o - t), target, online)


def update(agent: AgentState, batch: dict, weights, cfg: Config, hp: Hyperparams, nets: Networks):
    """One DDPG step on a batch (obs and next_obs as network inputs); returns the new agent,
    |TD error| per item (the critics' mean) and scalar metrics. Its matrix products run at cfg.agent.matmul_precision."""
    return at_matmul_precision(_update, cfg.agent.matmul_precision)(agent, batch, weights, cfg, hp, nets)


def at_matmul_precision(fn: Callable, name: str) -> Callable:
    """fn, whose matrix products (traced inside it) run at precision `name` (agent.matmul_precision):
    JAX resolves a product's default precision when it is traced, so a trainer's functions wrapped
    here are that precision wherever they are jitted."""
    precision = MATMUL_PRECISIONS[name]
    if precision is None:
        return fn

    def at_precision(*args, **kwargs):
        with jax.default_matmul_precision(precision):
            return fn(*args, **kwargs)
    # keeps fn's name (a partial's function's), which names the jitted program in profiles and logs
    at_precision.__name__ = at_precision.__qualname__ = getattr(fn, "__name__", None) or fn.func.__name__
    return at_precision


def _update(agent: AgentState, batch: dict, weights, cfg: Config, hp: Hyperparams, nets: Networks):
    obs, next_obs = batch["obs"], batch["next_obs"]
    with jax.named_scope("td_target"):  # the scopes label the kernels in a profile
        target = jax.lax.stop_gradient(td_target(
            nets, agent.target_actor, agent.target_critic, hp.reward_scale * batch["reward"], next_obs,
            batch["terminated"], batch.get("discount", hp.gamma)))  # n-step transitions carry gamma^m
    actor_tx, critic_tx = optimizers(cfg, hp)

    with jax.named_scope("critic_step"):
        (c_loss, td), c_grads = jax.value_and_grad(critic_loss, has_aux=True)(
            agent.critic, nets, obs, batch["action"], target, weights, hp.critic_l2)
        c_updates, critic_opt = critic_tx.update(c_grads, agent.critic_opt, agent.critic)
        critic = optax.apply_updates(agent.critic, c_updates)

    # The actor climbs the just-updated critic, or (baselines' DDPG, which computes both gradients
    # in one session run) the critic the batch started with.
    with jax.named_scope("actor_step"):
        a_loss, a_grads = jax.value_and_grad(actor_loss)(
            agent.actor, critic if cfg.agent.actor_after_critic else agent.critic, nets, obs)
        a_updates, actor_opt = actor_tx.update(a_grads, agent.actor_opt, agent.actor)
        actor = optax.apply_updates(agent.actor, a_updates)

    with jax.named_scope("soft_targets"):
        agent = AgentState(
            actor=actor, critic=critic,
            target_actor=soft_update(agent.target_actor, actor, hp.tau),
            target_critic=soft_update(agent.target_critic, critic, hp.tau),
            actor_opt=actor_opt, critic_opt=critic_opt)
    td_abs = jnp.mean(jnp.abs(td), axis=-1)
    metrics = {"critic_loss": c_loss, "actor_loss": a_loss, "td_abs": jnp.mean(td_abs), "q": jnp.mean(target)}
    return agent, td_abs, metrics

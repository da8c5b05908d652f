"""The fused training loop: act in all envs, store, then U updates, all inside one lax.scan.

    trainer = make_trainer(config)
    state = trainer.init(key)                       # the whole run as one pytree
    state, metrics = jax.jit(trainer.run_chunk)(state)   # iterations_per_chunk iterations on device
    train = make_train(config)                      # or all of it: train(key) -> (state, metrics)

One iteration: every env takes one step (random actions during warm-up, then the actor with its
exploration noise), the num_envs transitions enter the replay buffer, and U times: sample with
IS weights, critic step, actor step, soft target update, new priorities from |TD|; parameter-noise
sigma adapts every `adapt_every` updates. Scalar hyperparameters live in the state (Hyperparams),
so `jax.vmap(train)(keys, hparams)` runs seeds and variants in one program.
"""
from __future__ import annotations

from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
from flax import struct

from pddpg_jax import agent as agent_lib
from pddpg_jax import envs, epochs, noise, normalization, replay
from pddpg_jax.config import Config, Hyperparams, hyperparams
from pddpg_jax.evaluation import make_evaluate


@struct.dataclass
class TrainState:
    hparams: Hyperparams
    agent: agent_lib.AgentState
    normalizer: normalization.RunningStats
    replay: Any
    env_state: Any
    noise: noise.NoiseState
    episode_return: jax.Array   # running return of each env's current episode
    epochs: epochs.EpochStats
    key: jax.Array
    env_steps: jax.Array        # total env steps so far (all envs)
    updates: jax.Array          # gradient updates so far


class Trainer(NamedTuple):
    config: Config
    init: Callable            # (key, hparams=None) -> TrainState
    run_chunk: Callable       # TrainState -> (TrainState, metrics averaged over the chunk)
    evaluate: Callable        # (TrainState, key) -> {"eval_return", "eval_return_std"}
    train: Callable           # (key, hparams=None) -> (TrainState, metrics stacked per chunk)
    networks: agent_lib.Networks


def make_buffer(cfg: Config, hp: Hyperparams) -> replay.ReplayBuffer:
    r = cfg.replay
    if not r.prioritized:
        return replay.uniform(capacity=r.capacity)
    return replay.prioritized(capacity=r.capacity, alpha=hp.alpha, eps=r.eps, method=r.method)


def make_trainer(cfg: Config, env=None) -> Trainer:
    """Builds the pure functions of a run; `env` overrides cfg.env with any Brax-style Env."""
    base_env = envs.make_env(cfg.env.name if env is None else env, cfg.env.backend,
                             cfg.env.solver_iterations, cfg.env.ls_iterations)
    t, n = cfg.train, cfg.noise
    num_envs, kind = t.num_envs, n.kind
    train_env = envs.vectorize(base_env, num_envs, cfg.env.episode_length, cfg.env.action_repeat)
    obs_size, action_size = envs.observation_size(base_env), base_env.action_size
    low, high = envs.action_bounds(base_env)
    nets = agent_lib.make_networks(cfg, action_size)
    total_updates = max(cfg.total_updates, 1)
    normalize = lambda stats, x: normalization.normalize(stats, x, cfg.agent.obs_clip, cfg.agent.normalize_observations)
    evaluate_params = make_evaluate(base_env, nets.actor, t.num_eval_envs, cfg.env.episode_length,
                                    cfg.env.action_repeat, cfg.agent.obs_clip, cfg.agent.normalize_observations)

    def example_transition():
        obs, act, scalar = jnp.zeros(obs_size), jnp.zeros(action_size), jnp.zeros(())
        return {"obs": obs, "action": act, "reward": scalar, "next_obs": obs, "terminated": scalar}

    def init(key, hparams: Hyperparams | None = None) -> TrainState:
        hp = hyperparams(cfg) if hparams is None else hparams
        k_agent, k_env, k_noise, key = jax.random.split(key, 4)
        agent_state = agent_lib.init(k_agent, cfg, hp, nets, obs_size, action_size)
        perturbation = (noise.sample_perturbations(k_noise, agent_state.actor, num_envs)
                        if kind == "adaptive" else None)
        noise_state = noise.NoiseState(
            ou=jnp.full((num_envs, action_size), hp.ou_mu) if kind == "ou" else None,
            perturbation=perturbation, param_sigma=hp.sigma, param_distance=jnp.zeros(()))
        return envs.strong_types(TrainState(
            hparams=hp, agent=agent_state, normalizer=normalization.init(obs_size),
            replay=make_buffer(cfg, hp).init(example_transition()), env_state=train_env.reset(k_env),
            noise=noise_state, episode_return=jnp.zeros(num_envs), epochs=epochs.init(), key=key,
            env_steps=jnp.zeros((), jnp.int32), updates=jnp.zeros((), jnp.int32)))

    def explore(state: TrainState, key):
        """Actions in [-1, 1] for every env, and the noise state advanced by one step."""
        hp, ns = state.hparams, state.noise
        obs = normalize(state.normalizer, state.env_state.obs)
        params = state.agent.actor
        if kind == "adaptive":
            perturbed = noise.perturb(params, ns.perturbation, ns.param_sigma)
            return jax.vmap(nets.actor.apply)(perturbed, obs), ns
        action = nets.actor.apply(params, obs)
        if kind == "gaussian":
            return noise.gaussian(key, action, hp.sigma), ns
        if kind == "ou":
            ou = noise.ou_step(key, ns.ou, hp.ou_theta, hp.ou_mu, hp.sigma, hp.ou_dt)
            return jnp.clip(action + ou, -1.0, 1.0), ns.replace(ou=ou)
        return action, ns

    def after_episode_ends(ns: noise.NoiseState, hp: Hyperparams, params, done, key) -> noise.NoiseState:
        """Envs whose episode ended start the next one with a fresh OU process / perturbation."""
        if kind == "ou":
            return ns.replace(ou=noise.ou_reset_where(ns.ou, done, hp.ou_mu))
        if kind == "adaptive":
            return ns.replace(perturbation=noise.resample_where(key, ns.perturbation, params, done))
        return ns

    def learn(state: TrainState, key, buffer) -> tuple[TrainState, dict]:
        """U gradient updates, each on a fresh prioritized (or uniform) batch."""
        def one_update(carry, key):
            state = carry
            k_sample, k_adapt = jax.random.split(key)
            hp = state.hparams
            progress = jnp.minimum(state.updates / total_updates, 1.0)
            beta = hp.beta0 + (1.0 - hp.beta0) * progress
            batch, indices, weights = buffer.sample(state.replay, k_sample, t.batch_size, beta)
            agent_state, td_abs, metrics = agent_lib.update(
                state.agent, batch, weights, state.normalizer, cfg, hp, nets)
            replay_state = buffer.update(state.replay, indices, td_abs)
            ns = state.noise
            if kind == "adaptive":
                ns = jax.lax.cond(state.updates % n.adapt_every == 0,
                                  lambda ns: adapt_param_noise(ns, agent_state.actor, state, batch["obs"], k_adapt),
                                  lambda ns: ns, ns)
            state = state.replace(agent=agent_state, replay=replay_state, noise=ns,
                                  updates=state.updates + 1)
            return state, {**metrics, "beta": beta}

        state, metrics = jax.lax.scan(one_update, state, jax.random.split(key, t.updates_per_iteration))
        return state, jax.tree.map(jnp.mean, metrics)

    def adapt_param_noise(ns, actor_params, state, raw_obs, key):
        eps = noise.sample_perturbation(key, actor_params)
        distance = noise.action_distance(nets.actor.apply, actor_params, eps, ns.param_sigma,
                                         normalize(state.normalizer, raw_obs))
        sigma = noise.adapt_sigma(ns.param_sigma, distance, state.hparams.delta, n.adapt_factor)
        return ns.replace(param_sigma=sigma, param_distance=distance)

    def iteration(state: TrainState, _):
        hp = state.hparams
        buffer = make_buffer(cfg, hp)
        key, k_random, k_explore, k_noise, k_learn = jax.random.split(state.key, 5)
        warm_up = state.env_steps < t.learning_starts
        policy_action, ns = explore(state, k_explore)
        random_action = jax.random.uniform(k_random, policy_action.shape, minval=-1.0, maxval=1.0)
        action = jnp.where(warm_up, random_action, policy_action)

        env_state = train_env.step(state.env_state, envs.to_env_action(action, low, high))
        out = envs.step_outputs(env_state)
        transition = {"obs": state.env_state.obs, "action": action, "reward": out["reward"],
                      "next_obs": out["next_obs"], "terminated": out["terminated"]}
        done = out["done"]
        returns = state.episode_return + out["reward"]
        state = state.replace(
            key=key, env_state=env_state,
            replay=buffer.add(state.replay, transition),
            normalizer=normalization.update(state.normalizer, transition["obs"]),
            noise=after_episode_ends(ns, hp, state.agent.actor, done, k_noise),
            episode_return=jnp.where(done > 0, 0.0, returns),
            epochs=epochs.update(state.epochs, jnp.sum(jnp.where(done > 0, returns, 0.0)), jnp.sum(done),
                                 num_envs, t.epoch_steps),
            env_steps=state.env_steps + num_envs)

        can_learn = (state.env_steps >= t.learning_starts) & (t.updates_per_iteration > 0)
        empty = {k: jnp.zeros(()) for k in ("critic_loss", "actor_loss", "td_abs", "q", "beta")}
        state, metrics = jax.lax.cond(can_learn, lambda s: learn(s, k_learn, buffer),
                                      lambda s: (s, empty), state)
        metrics = {**metrics, "learned": can_learn.astype(jnp.float32),
                   "episodes": jnp.sum(done), "episode_return_sum": jnp.sum(jnp.where(done > 0, returns, 0.0))}
        return envs.strong_types(state), metrics

    def run_chunk(state: TrainState):
        state, m = jax.lax.scan(iteration, state, None, length=t.iterations_per_chunk)
        learned = jnp.maximum(m["learned"].sum(), 1.0)
        masked_mean = lambda x: jnp.sum(x * m["learned"]) / learned
        episodes = m["episodes"].sum()
        metrics = {k: masked_mean(m[k]) for k in ("critic_loss", "actor_loss", "td_abs", "q", "beta")}
        metrics.update(
            env_steps=state.env_steps, updates=state.updates, episodes=episodes,
            train_return=jnp.where(episodes > 0, m["episode_return_sum"].sum() / jnp.maximum(episodes, 1), jnp.nan),
            overall_reward=epochs.overall_reward(state.epochs),
            reward_history=epochs.reward_history(state.epochs),
            param_noise_sigma=state.noise.param_sigma, param_noise_distance=state.noise.param_distance,
            finite=jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in jax.tree.leaves(state.agent)])))
        return state, metrics

    def evaluate(state: TrainState, key):
        return evaluate_params(state.agent.actor, state.normalizer, key)

    def train(key, hparams: Hyperparams | None = None):
        k_init, k_eval = jax.random.split(key)
        state = init(k_init, hparams)
        nan_eval = {"eval_return": jnp.full((), jnp.nan), "eval_return_std": jnp.full((), jnp.nan)}

        def chunk(state, i):
            state, metrics = run_chunk(state)
            due = ((i + 1) % t.eval_every_chunks == 0) | (i == cfg.num_chunks - 1)
            ev = jax.lax.cond(due, lambda s: evaluate(s, jax.random.fold_in(k_eval, i)), lambda s: nan_eval, state)
            return state, {**metrics, **ev}

        return jax.lax.scan(chunk, state, jnp.arange(cfg.num_chunks))

    return Trainer(cfg, init, run_chunk, evaluate, train, nets)


def make_train(cfg: Config, env=None) -> Callable:
    """train(key, hparams=None) -> (final TrainState, metrics stacked per chunk)."""
    return make_trainer(cfg, env).train

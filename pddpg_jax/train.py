"""The fused training loop: act in all envs, store, then U updates, all inside one lax.scan.

    trainer = make_trainer(config)
    state = trainer.init(key)                            # the whole run as one pytree
    state, metrics = jax.jit(trainer.run_chunk)(state)   # iterations_per_chunk iterations on device
    train = make_train(config)                           # or all of it: train(key) -> (state, metrics)

One iteration (`iteration`, read it top to bottom): every env takes one step (`act_and_store`:
random actions during warm-up, then the actor with its exploration noise), the num_envs
transitions enter the replay buffer, and U times (`learn`): sample with IS weights, the
exploration's adaptation when due, critic step, actor step, soft target update, new priorities
from |TD|. Scalar hyperparameters live in the state (Hyperparams), so `jax.vmap(train)(keys,
hparams)` runs seeds of one variant in one program; `make_trainer(config, variants=[...])` runs
several variants' runs in one program, each with its own noise and replay (a grid: runs.Grid).
The updates are a learner component's (agent.Learner; agent.learner unless make_trainer is given another).
The phases are top-level functions of `Parts`, the static pieces of one program that
`make_trainer` builds once, and map over its runs through `parts.runs` (pddpg_jax/runs.py).
"""
from __future__ import annotations

import functools
from typing import Any, Callable, NamedTuple, Sequence

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from pddpg_jax import agent as agent_lib
from pddpg_jax import curves, envs, noise, normalization, nstep, obs_once, replay
from pddpg_jax import runs as runs_lib
from pddpg_jax import variants as variants_lib
from pddpg_jax.config import Config, Hyperparams, hyperparams
from pddpg_jax.evaluation import make_evaluate
from pddpg_jax.networks import Networks, Policy, make_networks, make_policy


@struct.dataclass
class TrainState:
    hparams: Hyperparams
    agent: Any                  # the learner's state (agent.AgentState for agent.learner)
    normalizer: normalization.RunningStats
    replay: Any
    env_state: Any
    noise: Any                  # the exploration's own state (noise.Exploration.init)
    nstep: Any                  # each env's last n steps (nstep.Window) with agent.n_step > 1, else None
    episode_return: jax.Array   # running return of each env's current episode
    episodes: curves.EpisodeStats   # the paper's two curves (baselines' definitions)
    key: jax.Array
    env_steps: jax.Array        # total env steps so far (all envs)
    updates: jax.Array          # gradient updates so far


class Trainer(NamedTuple):
    config: Config
    init: Callable            # (key, hparams=None) -> TrainState
    run_chunk: Callable       # TrainState -> (TrainState, metrics averaged over the chunk)
    evaluate: Callable        # (TrainState, key) -> {"eval_return", "eval_return_std", "eval_steps"}
    train: Callable           # (key, hparams=None) -> (TrainState, metrics stacked per chunk)
    networks: Networks
    policy: Policy
    run_state: Callable       # (TrainState, i) -> run i's state as its own program's (a grid's; one run: i = 0)
    learner: agent_lib.Learner  # its agent_state / from_agent_state: what checkpoints hold (checkpoint.save)


class Parts(NamedTuple):
    """The static pieces of one program, built once by make_trainer; every phase reads them."""
    cfg: Config
    env: Any                          # the vectorised training env
    nets: Networks
    policy: Policy
    learner: agent_lib.Learner        # the updates and the agent's state
    runs: Any                         # how the phases map over the program's runs (runs.OneRun | runs.Grid)
    hparams: Hyperparams              # the runs' own hyperparameters (init's default)
    obs_size: int
    action_size: int
    evaluate_params: Callable         # (actor params, normalizer, key) -> eval metrics


LEARNER_METRICS = ("critic_loss", "actor_loss", "td_abs", "q", "beta", "is_weight")


def buffer_layout(cfg: Config) -> dict:
    """The replay's storage layout: each obs once, env j's next transition num_envs slots on (obs_once);
    n-step transitions (next_obs n steps on) keep next_obs in every slot."""
    if cfg.agent.n_step > 1:
        return {}
    r, num_envs = cfg.replay, cfg.train.num_envs
    return dict(stride=num_envs, final_rows=obs_once.rows_for(r.capacity, num_envs, r.final_obs_every))


def make_buffer(cfg: Config, hp: Hyperparams) -> replay.ReplayBuffer:
    r, layout = cfg.replay, buffer_layout(cfg)
    if not r.prioritized:
        return replay.uniform(capacity=r.capacity, **layout)
    return replay.prioritized(capacity=r.capacity, alpha=hp.alpha, eps=r.eps, method=r.method,
                              weights_max=r.weights_max, **layout)


def _each_split(runs, key, n: int) -> tuple:
    """n keys split from each run's key, as a tuple (each entry one key per run)."""
    return runs.each(lambda k: tuple(jax.random.split(k, n)))(key)


def actor_params(parts: Parts, agent_state):
    """Each run's actor parameters (a flax tree), whatever the learner keeps."""
    return parts.runs.each(parts.learner.agent_state)(agent_state).actor


def init(parts: Parts, key, hparams: Hyperparams | None = None) -> TrainState:
    """A program's initial state from its runs' keys (one key for one run; a run axis for a grid)."""
    cfg, runs = parts.cfg, parts.runs
    hp = parts.hparams if hparams is None else hparams
    k_agent, k_env, k_noise, key = _each_split(runs, key, 4)

    agent_state = runs.each(parts.learner.init)(k_agent, hp)
    obs, action, scalar = jnp.zeros(parts.obs_size), jnp.zeros(parts.action_size), jnp.zeros(())
    example = {"obs": obs, "action": action, "reward": scalar, "next_obs": obs, "terminated": scalar}
    n, num_envs = cfg.agent.n_step, cfg.train.num_envs
    stored_example = {**example, "discount": scalar} if n > 1 else example  # n-step transitions carry gamma^m
    # Per run, whatever the key: a grid's run axis comes from mapping over the keys.
    per_run = lambda make: runs.each(lambda _: make())(k_env)
    _, stored = runs.by_replay(lambda buf, _: (None, buf.init(stored_example)), None, hp)
    _, noise_state = runs.by_noise(lambda e, _, k, actor, hp: (None, e.init(k, actor, hp)), None, k_noise,
                                   actor_params(parts, agent_state), hp)
    return envs.strong_types(TrainState(
        hparams=hp, agent=agent_state, normalizer=per_run(lambda: normalization.init(parts.obs_size)),
        replay=stored, env_state=runs.each(parts.env.reset)(k_env), noise=noise_state,
        nstep=per_run(lambda: nstep.init({**example, "done": scalar}, n, num_envs)) if n > 1 else None,
        episode_return=per_run(lambda: jnp.zeros(num_envs)), episodes=per_run(curves.init), key=key,
        env_steps=jnp.zeros((), jnp.int32), updates=jnp.zeros((), jnp.int32)))


def act_and_store(parts: Parts, state: TrainState, k_random, k_explore, k_noise) -> tuple[TrainState, dict]:
    """Every env takes one step (uniform random actions during warm-up, else the actor with its
    exploration noise); the transitions (n-step ones, once each env has n steps, with agent.n_step > 1)
    enter the buffer and the observation statistics; the envs whose episode ended start the next
    one with fresh exploration noise."""
    cfg, runs, hp, policy = parts.cfg, parts.runs, state.hparams, parts.policy
    num_envs = cfg.train.num_envs
    with jax.named_scope("explore"):  # the scopes label the kernels in a profile (experiments/profile_grid.py)
        obs = runs.each(policy.normalize)(state.normalizer, state.env_state.obs)
        policy_action, noise_state = runs.by_noise(lambda e, s, k, actor, o, hp: e.act(s, k, actor, o, hp),
                                                   state.noise, k_explore, actor_params(parts, state.agent), obs, hp)
        random_action = runs.each(lambda k: jax.random.uniform(k, (num_envs, parts.action_size), minval=-1.0,
                                                               maxval=1.0))(k_random)
        action = jnp.where(state.env_steps < cfg.train.learning_starts, random_action, policy_action)
    with jax.named_scope("env_step"):
        env_state = runs.each(lambda s, a: parts.env.step(s, policy.to_env(a)))(state.env_state, action)
        out = runs.each(envs.step_outputs)(env_state)
    # Baselines stores gym's done, time-limit ends included, as terminal (agent.bootstrap_time_limits=false).
    terminated = out["terminated"] if cfg.agent.bootstrap_time_limits else out["done"]
    transition = {"obs": state.env_state.obs, "action": action, "reward": out["reward"],
                  "next_obs": out["next_obs"], "terminated": terminated}
    done = out["done"]
    returns = state.episode_return + out["reward"]
    add = lambda buf, r, t: (None, buf.add(r, t))
    window = state.nstep
    with jax.named_scope("replay_add"):
        if window is None:
            _, stored = runs.by_replay(add, state.replay, hp, transition)
        else:
            window = runs.each(nstep.push)(window, {**transition, "done": done})
            emitted = lambda r: runs.by_replay(add, r, hp, runs.each(nstep.emit)(window, hp.gamma))[1]
            # Every run's window fills on the same step: one predicate for all.
            stored = jax.lax.cond(jnp.all(nstep.full(window)), emitted, lambda r: r, state.replay)
    with jax.named_scope("episode_end"):
        _, noise_state = runs.by_noise(lambda e, s, k, actor, d, hp: (None, e.on_episode_end(s, k, actor, d, hp)),
                                       noise_state, k_noise, actor_params(parts, state.agent), done, hp)
    state = state.replace(
        env_state=env_state, nstep=window, replay=stored, noise=noise_state,
        normalizer=runs.each(normalization.update)(state.normalizer, transition["obs"]),
        episode_return=jnp.where(done > 0, 0.0, returns),
        episodes=runs.each(curves.update)(state.episodes, returns, done),
        env_steps=state.env_steps + num_envs)
    ended = runs.each(lambda d, r: (jnp.sum(d), jnp.sum(jnp.where(d > 0, r, 0.0))))(done, returns)
    return state, {"episodes": ended[0], "episode_return_sum": ended[1]}


def adaptation_states(parts: Parts, stored, normalizer, hp, key, batch_obs):
    """The normalised states parameter noise measures its distance on: the update's batch, or with
    noise.adapt_batch=uniform a fresh batch drawn uniformly from the buffer, whatever its priorities
    (baselines' adapt_param_noise: memory.sample(batch_size)). `stored`: `stored_obs` of the replay."""
    if parts.cfg.noise.adapt_batch != "uniform":
        return batch_obs
    runs, size = parts.runs, batch_obs.shape[-2]
    draw = lambda buf, s, k: (s["obs"][replay.uniform_draw(s["size"], k, size)], None)
    drawn, _ = runs.by_replay(draw, stored, hp, key)
    return runs.each(parts.policy.normalize)(normalizer, drawn)


def stored_obs(parts: Parts, state: TrainState):
    """Each replay's stored observations and their count, without the priorities: what the adaptation reads,
    passed into its cond alone (a cond that held the priorities made XLA copy them before each update's write)."""
    return parts.runs.by_replay(lambda buf, r: (None, {"obs": r.storage["obs"], "size": r.size}), state.replay,
                                state.hparams)[1]


def adapt(parts: Parts, noise_state, key, actor, stored, normalizer, batch_obs, hp):
    """The exploration's adaptation (parameter noise's sigma), with the actor before this update's step:
    baselines' training.py adapts before agent.train()."""
    k_adapt, k_states = parts.runs.split(key, 2)
    obs = adaptation_states(parts, stored, normalizer, hp, k_states, batch_obs)
    adapted = lambda e, s, k, actor, o, hp: (None, e.adapt(s, k, actor, o, hp))
    return parts.runs.by_noise(adapted, noise_state, k_adapt, actor, obs, hp)[1]


def learn(parts: Parts, state: TrainState, key) -> tuple[TrainState, dict]:
    """U gradient updates, each on a fresh prioritized (or uniform) batch; metrics averaged."""
    cfg, policy, runs = parts.cfg, parts.policy, parts.runs

    def one_update(state: TrainState, key):
        k_sample, k_adapt = runs.split(key, 2)
        hp = state.hparams
        # Linear from beta0 at the first update to exactly 1 at the last one the run makes.
        last = cfg.total_updates - 1
        progress = jnp.minimum(state.updates / last, 1.0) if last > 0 else 1.0
        beta = 1.0 - (1.0 - hp.beta0) * (1.0 - progress)
        # The named scopes label the kernels in a profile (experiments/profile_update.py).
        with jax.named_scope("replay_sample"):
            sample = lambda buf, r, k, b: (buf.sample(r, k, cfg.train.batch_size, b), None)
            (batch, indices, weights), _ = runs.by_replay(sample, state.replay, hp, k_sample, beta)
            normalize = lambda stats, b: {**b, "obs": policy.normalize(stats, b["obs"]),
                                          "next_obs": policy.normalize(stats, b["next_obs"])}
            inputs = runs.each(normalize)(state.normalizer, batch)
        with jax.named_scope("noise_adapt"):
            due = state.updates % cfg.noise.adapt_every == 0  # one counter for all of a grid's runs: a cond
            noise_state = jax.lax.cond(due, functools.partial(adapt, parts), lambda s, *_: s, state.noise, k_adapt,
                                       actor_params(parts, state.agent), stored_obs(parts, state), state.normalizer,
                                       inputs["obs"], hp)
        agent_state, td_abs, metrics = runs.each(parts.learner.update)(state.agent, inputs, weights, hp)
        with jax.named_scope("replay_update"):
            _, stored = runs.by_replay(lambda buf, r, i, td: (None, buf.update(r, i, td)), state.replay, hp,
                                       indices, td_abs)
        state = state.replace(agent=agent_state, replay=stored, noise=noise_state, updates=state.updates + 1)
        # the batch's mean IS weight (1 for uniform replay): how much of the TD loss PER's weights leave
        return state, {**metrics, "beta": beta, "is_weight": runs.each(jnp.mean)(weights)}

    u = cfg.train.updates_per_iteration
    state, metrics = jax.lax.scan(one_update, state, runs.split(key, u))
    return state, jax.tree.map(lambda m: jnp.mean(m, axis=0), metrics)


def iteration(parts: Parts, state: TrainState, _) -> tuple[TrainState, dict]:
    t, runs = parts.cfg.train, parts.runs
    key, k_random, k_explore, k_noise, k_learn = _each_split(runs, state.key, 5)
    state, episode_metrics = act_and_store(parts, state.replace(key=key), k_random, k_explore, k_noise)
    # A grid's env_steps is one counter for all its runs, so this stays a branch, not a select over the state.
    can_learn = (state.env_steps >= t.learning_starts) & (t.updates_per_iteration > 0)
    shapes = jax.eval_shape(lambda s: learn(parts, s, k_learn)[1], state)
    skipped = jax.tree.map(lambda x: jnp.zeros(x.shape, x.dtype), shapes)
    state, metrics = jax.lax.cond(can_learn, lambda s: learn(parts, s, k_learn), lambda s: (s, skipped), state)
    return envs.strong_types(state), {**metrics, **episode_metrics, **runs.noise_metrics(state.noise),
                                      "learned": can_learn.astype(jnp.float32)}


def run_chunk(parts: Parts, state: TrainState):
    runs = parts.runs
    state = state.replace(env_state=runs.each(lambda s: envs.draw_ahead(parts.env, s))(state.env_state))
    state, m = jax.lax.scan(functools.partial(iteration, parts), state, None,
                            length=parts.cfg.train.iterations_per_chunk)
    over_chunk = lambda x, weights: jnp.tensordot(weights, x, axes=1)  # a weighted sum over the iterations
    learned = m["learned"]
    episodes = m["episodes"].sum(0)
    metrics = {k: over_chunk(m[k], learned) / jnp.maximum(learned.sum(), 1.0) for k in LEARNER_METRICS}
    explored = {k: m[k].mean(0) for k in runs.noise_metrics(state.noise)}
    every_run = lambda x: x + jnp.zeros_like(episodes, dtype=jnp.result_type(x))  # a grid's shared values, per run
    finite = lambda agent: jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in jax.tree.leaves(agent)]))
    lost, _ = runs.by_replay(lambda buf, r: (replay.lost_final_obs(r), None), state.replay, state.hparams)
    metrics = {k: every_run(v) for k, v in metrics.items()}
    metrics.update(
        env_steps=every_run(state.env_steps), updates=every_run(state.updates), episodes=episodes,
        trained=every_run(jnp.all(learned > 0)),
        train_return=jnp.where(episodes > 0, m["episode_return_sum"].sum(0) / jnp.maximum(episodes, 1), jnp.nan),
        epoch=every_run(state.env_steps / parts.cfg.train.epoch_steps),  # the paper's x axis
        overall_reward=runs.each(curves.overall_reward)(state.episodes),
        reward_history=runs.each(curves.reward_history)(state.episodes),
        finite=runs.each(finite)(state.agent),
        replay_lost_final_obs=lost,
        **explored)
    return state, metrics


def evaluate(parts: Parts, state: TrainState, key):
    return parts.runs.each(parts.evaluate_params)(actor_params(parts, state.agent), state.normalizer, key)


def run_state(parts: Parts, state: TrainState, i: int) -> TrainState:
    """Run i of a program's state, as the state of that run's own program (a grid keeps its replay and
    noise per group, its counters once)."""
    runs = parts.runs
    if isinstance(runs, runs_lib.OneRun):
        if i != 0:
            raise IndexError(f"run {i} of a one-run program; it has run 0 only")
        return state
    pick = lambda tree, j: jax.tree.map(lambda x: x[j], tree)
    own = lambda groups, states: next(pick(s, int(np.flatnonzero(g.runs == i)[0]))
                                      for g, s in zip(groups, states) if i in g.runs)
    shared = ("env_steps", "updates", "replay", "noise")
    fields = {f: pick(getattr(state, f), i) for f in state.__dataclass_fields__ if f not in shared}
    return state.replace(**fields, replay=own(runs.replay, state.replay), noise=own(runs.noise, state.noise))


def run_keys(key) -> tuple[jax.Array, jax.Array]:
    """(init key, evaluation key) of a run's key; the CLI and `train` both use these, so a seed
    gives the same run either way. Evaluation after chunk i uses fold_in(evaluation key, i)."""
    k_init, k_eval = jax.random.split(key)
    return k_init, k_eval


def train(parts: Parts, key, hparams: Hyperparams | None = None):
    cfg, runs = parts.cfg, parts.runs
    k_init, k_eval = runs.each(run_keys)(key)
    state = init(parts, k_init, hparams)

    def chunk(state, i):
        state, metrics = run_chunk(parts, state)
        keys = runs.each(lambda k: jax.random.fold_in(k, i))(k_eval)
        shapes = jax.eval_shape(lambda s: evaluate(parts, s, keys), state)
        not_evaluated = lambda x: jnp.full(x.shape, jnp.nan if jnp.issubdtype(x.dtype, jnp.floating) else -1, x.dtype)
        nan_eval = jax.tree.map(not_evaluated, shapes)
        ev = jax.lax.cond(cfg.evaluation_due(i), lambda s: evaluate(parts, s, keys), lambda s: nan_eval, state)
        return state, {**metrics, **ev}

    return jax.lax.scan(chunk, state, jnp.arange(cfg.num_chunks))


def make_parts(cfg: Config, env=None, variants: Sequence[str] | None = None,
               learner: Callable = agent_lib.learner) -> Parts:
    """The static pieces of a program; `env` overrides cfg.env with any Brax-style Env. `variants`
    (one "algo:noise" per run) makes a grid: runs along a leading axis, each with its variant's own
    noise and replay (runs.Grid), and cfg's other fields. `learner(cfg, networks, obs_size, action_size)`
    makes the learner (agent.Learner) that every run updates with."""
    e, t, n = cfg.env, cfg.train, cfg.noise
    base_env = envs.make_env(e.name if env is None else env, e.backend, e.solver_iterations, e.ls_iterations)
    obs_size, action_size = envs.observation_size(base_env), base_env.action_size
    nets = make_networks(cfg, action_size)
    policy = make_policy(cfg, nets.actor, envs.action_bounds(base_env))

    def exploration(kind: str) -> noise.Exploration:
        return noise.make(kind, nets.actor.apply, t.num_envs, action_size, n.adapt_factor, n.env_scale_min,
                          n.perturbed_copy)

    def buffer_maker(prioritized: bool) -> Callable:
        return functools.partial(make_buffer, cfg.replace(replay={"prioritized": prioritized}))

    if variants is None:
        mapper, hp = runs_lib.OneRun(exploration(n.kind), buffer_maker(cfg.replay.prioritized)), hyperparams(cfg)
    else:
        configs = [variants_lib.variant_config(cfg, v) for v in variants]
        mapper = runs_lib.Grid(len(configs), noise=runs_lib.groups_of([c.noise.kind for c in configs], exploration),
                               replay=runs_lib.groups_of([c.replay.prioritized for c in configs], buffer_maker))
        hp = variants_lib.stack([hyperparams(c) for c in configs])
    return Parts(
        cfg=cfg, env=envs.vectorize(base_env, t.num_envs, e.episode_length, e.action_repeat, reset=e.reset),
        nets=nets, policy=policy, learner=learner(cfg, nets, obs_size, action_size), runs=mapper, hparams=hp,
        obs_size=obs_size, action_size=action_size,
        evaluate_params=make_evaluate(base_env, policy, t.num_eval_envs, e.episode_length, e.action_repeat))


def make_trainer(cfg: Config, env=None, variants: Sequence[str] | None = None,
                 learner: Callable = agent_lib.learner) -> Trainer:
    """Builds the pure functions of a run; `env` overrides cfg.env with any Brax-style Env. With
    `variants` (one "algo:noise" per run, e.g. variants.runs_of(VARIANTS, seeds)), of a grid: its
    functions take and give every run at once along a leading axis (init(keys) with keys of shape
    (runs,)), each run as its variant's own program would train it. `learner(cfg, networks, obs_size,
    action_size) -> agent.Learner` makes the updates (default: agent.learner, XLA's; an opt-in one:
    pddpg_jax.experimental.fused.learner)."""
    parts = make_parts(cfg, env, variants, learner)
    # Every matrix product of the run (acting, updates, sigma's distance, evaluation) at one precision.
    bind = lambda fn: agent_lib.at_matmul_precision(functools.partial(fn, parts), cfg.agent.matmul_precision)
    return Trainer(cfg, bind(init), bind(run_chunk), bind(evaluate), bind(train), parts.nets, parts.policy,
                   functools.partial(run_state, parts), parts.learner)


def make_train(cfg: Config, env=None) -> Callable:
    """train(key, hparams=None) -> (final TrainState, metrics stacked per chunk)."""
    return make_trainer(cfg, env).train

"""The fused loop on Brax's tiny `fast` env: vmap, hyperparameter variants, chunking, exploration wiring."""
import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import pddpg_jax as pj
from helpers import leaves_close, small_config
from pddpg_jax import agent as agent_lib
from pddpg_jax import replay


@pytest.fixture(scope="module")
def adaptive_trainer():
    return pj.make_trainer(small_config("adaptive"))


def test_vmap_over_two_seeds_equals_two_single_runs():
    # Short on purpose: RL amplifies float rounding (batched vs. unbatched matmuls sum in another
    # order; one flipped stratum boundary changes a batch), so long runs drift apart by ~1e-3. At 26
    # updates (160 steps) the two already differed by 4e-4 of a weight on some CPUs (jax 0.10.2), so
    # one chunk of 80 steps: 6 updates, in which a run mixed up with another seed still differs by O(1).
    trainer = pj.make_trainer(small_config("adaptive", total_steps=80, iterations_per_chunk=10))
    keys = jax.random.split(jax.random.PRNGKey(0), 2)
    both_state, both_metrics = jax.jit(jax.vmap(trainer.train))(keys)
    single = jax.jit(trainer.train)
    for i in range(2):
        state, metrics = single(keys[i])
        assert int(state.updates) > 0
        leaves_close(jax.tree.map(lambda x: x[i], both_state.agent), state.agent, rtol=1e-5, atol=1e-7)
        replay_i = jax.tree.map(lambda x: x[i], both_state.replay)
        leaves_close(replay_i.storage, state.replay.storage, rtol=1e-5, atol=1e-7)
        # Priorities are (|td| + eps) ** alpha: a TD error near 0 is a difference of O(1) values, so its
        # rounding is absolute (~1e-7) and alpha < 1 magnifies it in the leaf. Compare the |td| + eps.
        alpha = trainer.config.replay.alpha
        np.testing.assert_allclose(np.asarray(replay_i.priorities) ** (1 / alpha),
                                   np.asarray(state.replay.priorities) ** (1 / alpha), rtol=1e-5, atol=1e-7)
        for k in ("critic_loss", "actor_loss", "eval_return", "param_noise_sigma"):
            np.testing.assert_allclose(both_metrics[k][i], metrics[k], rtol=1e-5, atol=1e-7)
    # Different seeds really are different runs.
    assert not np.allclose(both_state.agent.actor["params"]["Dense_0"]["kernel"][0],
                           both_state.agent.actor["params"]["Dense_0"]["kernel"][1])


def test_the_loop_counts_steps_updates_and_learns_something(adaptive_trainer):
    cfg = adaptive_trainer.config
    state, m = jax.jit(adaptive_trainer.train)(jax.random.PRNGKey(1))
    assert int(state.env_steps) == cfg.num_iterations * cfg.train.num_envs == 640
    # Updates run in every iteration that ends with >= learning_starts transitions stored (the 8th on).
    learning_iterations = cfg.num_iterations - cfg.train.learning_starts // cfg.train.num_envs + 1
    assert int(state.updates) == learning_iterations * cfg.train.updates_per_iteration
    assert int(state.replay.size) == 512  # full: 640 steps into a ring of 512
    np.testing.assert_array_equal(m["env_steps"], np.arange(1, 5) * 160)
    assert np.isnan(m["eval_return"][0]) and np.isfinite(m["eval_return"][1])  # evaluated every 2nd chunk
    assert np.all(np.isfinite(m["critic_loss"])) and np.all(m["beta"][1:] > m["beta"][:-1])
    # Parameter noise adapted away from its initial sigma and measured a distance.
    assert float(state.noise.sigma) != pytest.approx(0.2)
    assert float(state.noise.distance) > 0


def test_scalar_hyperparameters_vmap_in_one_program():
    """PDDPG (alpha=0.6) and DDPG-by-alpha=0 as two rows of one compiled program."""
    trainer = pj.make_trainer(small_config("gaussian"))
    hp = pj.hyperparams(trainer.config)
    alphas = jnp.array([0.0, 0.6])
    stacked = jax.tree.map(lambda x: jnp.stack([x, x]), hp).replace(alpha=alphas, actor_lr=jnp.array([1e-4, 3e-4]))
    keys = jnp.stack([jax.random.PRNGKey(2)] * 2)
    state, _ = jax.jit(jax.vmap(trainer.train))(keys, stacked)
    probs = jax.vmap(lambda s, a: pj.replay.prioritized(512, alpha=a).probabilities(s))(state.replay, alphas)
    np.testing.assert_allclose(probs[0], 1 / 512, rtol=1e-5)  # alpha = 0: uniform
    assert float(jnp.std(probs[1])) > 1e-5                   # alpha = 0.6: prioritized
    np.testing.assert_allclose(state.hparams.actor_lr, [1e-4, 3e-4])


def test_ddpg_switch_uses_uniform_replay_with_the_same_program_shape():
    ddpg = pj.make_trainer(small_config("none", prioritized=False))
    pddpg = pj.make_trainer(small_config("none", prioritized=True))
    s_d, m_d = jax.jit(ddpg.train)(jax.random.PRNGKey(3))
    s_p, m_p = jax.jit(pddpg.train)(jax.random.PRNGKey(3))
    assert isinstance(s_d.replay, replay.UniformState) and isinstance(s_p.replay, replay.PrioritizedState)
    # Same data collected up to the first update; prioritized sampling then changes the learning.
    assert not np.allclose(s_d.agent.critic["params"]["Dense_0"]["kernel"], s_p.agent.critic["params"]["Dense_0"]["kernel"])
    assert np.all(np.isfinite(m_d["critic_loss"])) and np.all(np.isfinite(m_p["critic_loss"]))
    # The batches' mean IS weight: 1 under uniform replay, below 1 under PER (normalised by the buffer's largest).
    np.testing.assert_array_equal(m_d["is_weight"], 1.0)
    assert np.all((m_p["is_weight"] > 0) & (m_p["is_weight"] < 1)), m_p["is_weight"]


def test_chunks_do_not_retrace(adaptive_trainer):
    traces = []

    def run(state):
        traces.append(1)
        return adaptive_trainer.run_chunk(state)
    run = jax.jit(run, donate_argnums=0)
    state = jax.jit(adaptive_trainer.init)(jax.random.PRNGKey(4))
    for _ in range(3):
        state, metrics = run(state)
    assert len(traces) == 1
    assert int(metrics["env_steps"]) == 3 * 20 * 8


@pytest.mark.parametrize("kind", ["none", "gaussian", "ou"])
def test_every_exploration_mode_runs_and_action_noise_is_off_in_evaluation(kind):
    trainer = pj.make_trainer(small_config(kind, total_steps=320))
    state, m = jax.jit(trainer.train)(jax.random.PRNGKey(5))
    assert np.all(np.isfinite(m["critic_loss"]))
    if kind == "ou":
        assert state.noise.shape == (8, 1) and float(jnp.abs(state.noise).max()) > 0
    # Evaluation is noise-free: `fast` starts every episode in the same state whatever the key, so
    # any randomness in the returns of differently keyed evaluations would be exploration noise.
    ev = jax.jit(trainer.evaluate)
    returns = [float(ev(state, jax.random.PRNGKey(k))["eval_return"]) for k in range(3)]
    assert len(set(returns)) == 1 and float(ev(state, jax.random.PRNGKey(0))["eval_return_std"]) == 0.0


def test_bring_your_own_env():
    from pddpg_jax import envs
    custom = envs.make_env("fast")
    cfg = dataclasses.replace(small_config("none", total_steps=160), env=pj.EnvConfig(name=custom, episode_length=12))
    state, m = jax.jit(pj.make_train(cfg))(jax.random.PRNGKey(6))
    assert int(state.env_steps) == 160
    assert pj.Config(env=custom).env.name is custom


def test_beta_anneals_from_beta0_at_the_first_update_to_exactly_1_at_the_last():
    # One update per iteration and per chunk, so each chunk's beta is one update's. Warm-up
    # iterations make no update and must not count (8 of the 20 iterations here).
    cfg = small_config("none", total_steps=160, iterations_per_chunk=1, updates_per_iteration=1, learning_starts=64)
    state, m = jax.jit(pj.make_train(cfg))(jax.random.PRNGKey(7))
    made = np.diff(np.concatenate([[0], np.asarray(m["updates"])])) > 0
    betas = np.asarray(m["beta"])[made]
    assert int(state.updates) == cfg.total_updates == len(betas) == 13
    assert betas[0] == pytest.approx(cfg.replay.beta0, rel=1e-6) and betas[-1] == 1.0
    np.testing.assert_allclose(np.diff(betas), (1 - cfg.replay.beta0) / 12, rtol=1e-5)


def recorded_keys(monkeypatch, cfg, chunks=1):
    """{stream: [key data, ...]} of the keys that a run's parts really receive, recorded as the compiled
    run executes: the agent's init, the training and evaluation envs' resets, every function of the
    exploration and the replay buffer's sampling."""
    from brax.envs.base import Wrapper
    from pddpg_jax import agent, envs, noise, replay

    seen = {}

    def record(stream, key):
        data = jax.random.key_data(key) if jnp.issubdtype(key.dtype, jax.dtypes.prng_key) else key
        jax.debug.callback(lambda k: seen.setdefault(stream, []).extend(map(tuple, np.asarray(k).reshape(-1, 2))),
                           data)

    def spy(stream, fn, key_at):
        def wrapped(*args):
            record(stream, args[key_at])
            return fn(*args)
        return wrapped

    class RecordedResets(Wrapper):
        def reset(self, rng):
            record("env reset", rng)
            return self.env.reset(rng)

    vectorize, make, prioritized = envs.vectorize, noise.make, replay.prioritized
    monkeypatch.setattr(agent, "init", spy("agent init", agent.init, 0))
    monkeypatch.setattr(envs, "vectorize", lambda *a, **kw: RecordedResets(vectorize(*a, **kw)))
    monkeypatch.setattr(noise, "make", lambda *a, **kw: (lambda e: e._replace(
        init=spy("noise init", e.init, 0), act=spy("noise act", e.act, 1),
        on_episode_end=spy("noise on_episode_end", e.on_episode_end, 1), adapt=spy("noise adapt", e.adapt, 1)))(
        make(*a, **kw)))
    monkeypatch.setattr(replay, "prioritized", lambda *a, **kw: (lambda b: b._replace(
        sample=spy("replay sample", b.sample, 1)))(prioritized(*a, **kw)))
    trainer = pj.make_trainer(cfg)
    state = jax.jit(trainer.init)(jax.random.PRNGKey(3))
    run_chunk, evaluate = jax.jit(trainer.run_chunk), jax.jit(trainer.evaluate)
    for chunk in range(chunks):
        state, _ = run_chunk(state)
        evaluate(state, jax.random.fold_in(jax.random.PRNGKey(4), chunk))
    jax.effects_barrier()
    return seen


def test_every_random_stream_of_a_run_is_its_own(monkeypatch):
    """No two parts of a run (and no two steps of one part) ever receive the same key."""
    cfg = small_config("adaptive", total_steps=160, iterations_per_chunk=10, learning_starts=16)
    seen = recorded_keys(monkeypatch, cfg, chunks=2)
    streams = ("agent init", "env reset", "noise init", "noise act", "noise on_episode_end", "noise adapt",
               "replay sample")
    assert set(seen) == set(streams), sorted(seen)
    everything = [k for stream in streams for k in seen[stream]]
    repeated = {k: [s for s in streams if k in seen[s]] for k in everything if everything.count(k) > 1}
    assert not repeated, repeated


def test_evaluation_ignores_what_an_env_reports_after_its_episode_ended():
    from brax.envs.base import Wrapper
    from pddpg_jax import envs

    class EndsAfterThreeSteps(Wrapper):  # reward 1 per step, then done, then NaN rewards
        def reset(self, rng):
            state = self.env.reset(rng)
            return state.replace(info={**state.info, "t": jnp.zeros(())})

        def step(self, state, action):
            t = state.info["t"] + 1
            state = self.env.step(state, action)
            return state.replace(reward=jnp.where(t > 3, jnp.nan, 1.0), done=(t >= 3).astype(jnp.float32),
                                 info={**state.info, "t": t})

    trainer = pj.make_trainer(small_config("none", total_steps=160), env=EndsAfterThreeSteps(envs.make_env("fast")))
    state = jax.jit(trainer.init)(jax.random.PRNGKey(0))
    result = jax.jit(trainer.evaluate)(state, jax.random.PRNGKey(1))
    assert float(result["eval_return"]) == 3.0 and float(result["eval_return_std"]) == 0.0
    assert int(result["eval_steps"]) == 3  # it stops once every episode has ended, not at the 12-step limit


@pytest.mark.parametrize("mode, drawn_ahead", [("fresh", False), ("ahead", True)])
def test_env_reset_mode_reaches_the_training_envs(mode, drawn_ahead):
    cfg = small_config("none", total_steps=160)
    trainer = pj.make_trainer(cfg.replace(env={"reset": mode}))
    state = jax.eval_shape(trainer.init, jax.random.PRNGKey(0))
    assert ("next_obs" in state.env_state.info) == drawn_ahead


def test_the_trainer_updates_with_the_learner_it_is_given():
    """make_trainer's learner is what every update runs: one whose update keeps its state leaves the agent
    at its init while the core's moves it, over the same number of updates."""
    def frozen(cfg, nets, obs_size, action_size):
        core = agent_lib.learner(cfg, nets, obs_size, action_size)
        return core._replace(update=lambda state, *args: (state, *core.update(state, *args)[1:]))

    cfg = small_config("none", total_steps=160, iterations_per_chunk=10)
    start = jax.jit(pj.make_trainer(cfg).init)(jax.random.PRNGKey(0))
    moved, _ = jax.jit(pj.make_trainer(cfg).run_chunk)(start)
    kept, _ = jax.jit(pj.make_trainer(cfg, learner=frozen).run_chunk)(start)
    assert int(kept.updates) == int(moved.updates) > 0
    leaves_close(kept.agent, start.agent, rtol=0, atol=0)
    assert not np.allclose(moved.agent.actor["params"]["Dense_0"]["bias"], start.agent.actor["params"]["Dense_0"]["bias"])


def test_clipped_double_q_trains_two_critics_in_the_loop():
    cfg = small_config("gaussian", total_steps=160, iterations_per_chunk=10)
    cfg = cfg.replace(agent={"clipped_double_q": True})
    state, m = jax.jit(pj.make_trainer(cfg).train)(jax.random.PRNGKey(0))
    kernel = state.agent.critic["params"]["VmapCritic_0"]["Dense_0"]["kernel"]
    assert kernel.shape[0] == 2 and not np.allclose(kernel[0], kernel[1])
    assert int(state.updates) > 0 and np.all(np.isfinite(m["critic_loss"][1:]))
    # priorities are the critics' mean |TD|: refreshed, so not all at the initial maximum any more
    stored = np.asarray(state.replay.priorities)[: int(state.replay.size)]
    assert len(np.unique(stored)) > 10

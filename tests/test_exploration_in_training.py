"""In a real training run, parameter noise, action noise and prioritized replay do what they claim.

Three short runs on Brax's physics-free `fast` env (`run_config`: 1,600 env steps over 8 envs,
U = 2, 386 updates, a full 512-slot ring buffer at the end), made once per module and read from
their final state:
  * adaptive parameter noise, prioritized replay. The actions stored by the last 10 iterations
    differ from the final clean actor's on the same stored observations by about noise.delta:
    the perturbation reached the actions the envs took. Sigma, started at 0.01, where the
    perturbed actor is only ~0.025 away from the clean one, has moved to where it is about delta
    away (median over 64 fresh perturbations on the buffer's states).
  * Gaussian action noise, prioritized replay. The stored actions differ from the clean actor's
    by about noise.sigma. The buffer's priorities are uneven, almost none is still at the
    new-item maximum, they rank the items as their |TD| under the final networks does, and the
    run's own sampler (beta 1, 1,000 batches) draws items whose stored priority and current |TD|
    are well above the buffer's averages.
  * no noise, uniform replay (algo=ddpg). The stored actions equal the final clean actor's up
    to the drift of the last 10 iterations' updates (the yardstick for the two above), and the
    sampler draws items of average |TD|.
Each check is a function that raises AssertionError. The `test_*_catch_*` tests plant a bug in the
library (monkeypatched for one run) and require the check to fail, so none can pass vacuously.

Measured over seeds 0-7 (this CPU), threshold in brackets, planted bugs (seeds 0-2) after "|":
  stored - clean actions, RMS: adaptive 0.158-0.300 [0.05, 0.5], Gaussian 0.180-0.223 [0.05, 0.3],
    none 0.0002-0.004 [< 0.02] | act ignoring the perturbation or the noise: 0.0007-0.0063
  distance at the final sigma 0.164-0.274 [0.1, 0.4], at the initial sigma 0.022-0.027 [< 0.1]
    | sigma never adapted: 0.020-0.026
  share of items still at the new-item priority 0.8-1.6% [< 20%], priority std/mean 1.31-1.63
    [> 0.3], rank correlation of priority and |TD| 0.60-0.79 [> 0.35] | buffer.update not called:
    100% and 0; random priorities instead of |TD|: rank correlation 0.04-0.17
  drawn / buffer mean priority 2.75-3.66 [> 1.5], drawn / buffer mean |TD| 1.53-2.10 [> 1.2]
    | buffer.update not called: 1.000 and 0.99-1.006; uniform replay's |TD| ratio 0.988-1.006 [0.9, 1.1]
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import pddpg_jax as pj
from helpers import small_config
from pddpg_jax import agent as agent_lib
from pddpg_jax import noise as noise_lib
from pddpg_jax import replay
from pddpg_jax import train as train_lib

DELTA = 0.2           # noise.delta: the adaptive run's target distance
INITIAL_SIGMA = 0.01  # the adaptive run's initial parameter-noise sigma, far below the one that gives DELTA
SIGMA = 0.2           # the Gaussian run's action-noise sigma
LAST = 10             # compare the actions of the last LAST iterations (LAST x 8 transitions)


def run_config(kind: str, prioritized: bool) -> pj.Config:
    # Sigma adapts every 2 updates by 5% (defaults: every 50 by 1%), so that ~380 updates are
    # enough for it to settle; episodes of 50 steps keep a perturbation for 50 actions.
    cfg = small_config(kind, prioritized, total_steps=1600, iterations_per_chunk=50, eval_every_chunks=100)
    return cfg.replace(env={"episode_length": 50},
                       noise={"sigma": INITIAL_SIGMA if kind == "adaptive" else SIGMA, "delta": DELTA,
                              "adapt_every": 2, "adapt_factor": 1.05})


def train(kind: str, prioritized: bool, seed: int = 0):
    trainer = pj.make_trainer(run_config(kind, prioritized))
    state, _ = jax.jit(trainer.train)(jax.random.PRNGKey(seed))
    return trainer, state


@pytest.fixture(scope="module")
def runs():
    cache = {}

    def get(kind, prioritized):
        if (kind, prioritized) not in cache:
            cache[kind, prioritized] = train(kind, prioritized)
        return cache[kind, prioritized]
    return get


# ----------------------------------------------------------------------------
# Measurements on a final state.


def action_gap(trainer, state, iterations: int = LAST) -> float:
    """RMS difference between the actions stored by the last `iterations` iterations and the final
    clean actor's on the same stored observations (both in the unit box)."""
    r, cap = state.replay, trainer.config.replay.capacity
    slots = (r.insert_pos - 1 - jnp.arange(iterations * trainer.config.train.num_envs)) % cap
    obs, taken = r.storage["obs"][slots], r.storage["action"][slots]
    clean = trainer.policy.actor.apply(state.agent.actor, trainer.policy.normalize(state.normalizer, obs))
    return float(jnp.sqrt(jnp.mean(jnp.square(taken - clean))))


def perturbed_distance(trainer, state, sigma, draws: int = 64) -> float:
    """Median over `draws` fresh perturbations of the action-space distance between the actor
    perturbed with `sigma` and the clean one, on the buffer's observations."""
    obs = trainer.policy.normalize(state.normalizer, state.replay.storage["obs"][: int(state.replay.size)])
    params = state.agent.actor

    def one(key):
        eps = noise_lib.sample_perturbation(key, params)
        return noise_lib.action_distance(trainer.policy.actor.apply, params, eps, sigma, obs)
    return float(jnp.median(jax.vmap(one)(jax.random.split(jax.random.PRNGKey(1), draws))))


def stored_leaves(trainer, state) -> np.ndarray:
    """The stored items' priority leaves p ** alpha (replay.method=cumsum's flat leaves)."""
    return np.asarray(state.replay.priorities)[: int(state.replay.size)]


def td_abs(trainer, state) -> np.ndarray:
    """|TD error| of every stored item under the final networks (as the update computes it)."""
    s = replay.transitions(state.replay, jnp.arange(trainer.config.replay.capacity))
    hp, a, nets = state.hparams, state.agent, trainer.networks
    obs = trainer.policy.normalize(state.normalizer, s["obs"])
    next_obs = trainer.policy.normalize(state.normalizer, s["next_obs"])
    y = agent_lib.td_target(nets, a.target_actor, a.target_critic, hp.reward_scale * s["reward"], next_obs,
                            s["terminated"], hp.gamma)
    return np.asarray(jnp.abs(y - nets.critic.apply(a.critic, obs, s["action"])))[: int(state.replay.size)]


def drawn_slots(trainer, state, batches: int = 1000) -> np.ndarray:
    """Slots drawn by the run's own sampler (beta = 1) in `batches` batches of the run's size."""
    cfg = trainer.config
    buffer = train_lib.make_buffer(cfg, state.hparams)
    keys = jax.random.split(jax.random.PRNGKey(2), batches)
    _, slots, _ = jax.vmap(lambda k: buffer.sample(state.replay, k, cfg.train.batch_size, 1.0))(keys)
    return np.asarray(slots).ravel()


def ranks(x):
    return np.argsort(np.argsort(x))


# ----------------------------------------------------------------------------
# Checks (each raises AssertionError with the measured numbers).


def check_clean_actions(trainer, state):
    gap = action_gap(trainer, state)
    assert gap < 0.1 * SIGMA, f"without noise the stored actions are {gap:.4f} (RMS) from the clean actor's"
    return gap


def check_parameter_noise_reaches_the_actions(trainer, state):
    gap = action_gap(trainer, state)
    assert 0.25 * DELTA < gap < 2.5 * DELTA, f"stored actions are {gap:.4f} (RMS) from the clean actor's; delta {DELTA}"
    return gap


def check_sigma_adapted_to_delta(trainer, state):
    sigma = float(state.noise.sigma)
    at_final, at_initial = perturbed_distance(trainer, state, sigma), perturbed_distance(trainer, state, INITIAL_SIGMA)
    assert 0.5 * DELTA < at_final < 2 * DELTA, f"sigma {sigma:.4f} gives distance {at_final:.4f}; delta {DELTA}"
    assert at_initial < 0.5 * DELTA, \
        f"the initial sigma {INITIAL_SIGMA} already gives distance {at_initial:.4f}: adaptation would not be tested"
    return sigma, at_final, at_initial


def check_action_noise_reaches_the_actions(trainer, state):
    gap = action_gap(trainer, state)
    assert 0.25 * SIGMA < gap < 1.5 * SIGMA, f"stored actions are {gap:.4f} (RMS) from the clean actor's; sigma {SIGMA}"
    return gap


def check_priorities_come_from_td(trainer, state):
    leaves = stored_leaves(trainer, state)
    at_max = float(np.mean(leaves == float(state.replay.max_priority)))
    spread = float(leaves.std() / leaves.mean())
    rank_corr = float(np.corrcoef(ranks(leaves), ranks(td_abs(trainer, state)))[0, 1])
    assert at_max < 0.2, f"{at_max:.0%} of the stored items still have the new-item priority"
    assert spread > 0.3, f"priorities are nearly uniform (std/mean {spread:.3f})"
    assert rank_corr > 0.35, f"stored priorities do not rank items as their |TD| does (rank correlation {rank_corr:.3f})"
    return at_max, spread, rank_corr


def check_sampler_prefers_high_priority(trainer, state):
    slots = drawn_slots(trainer, state)
    leaves = stored_leaves(trainer, state)
    td = td_abs(trainer, state)
    leaf_ratio, td_ratio = leaves[slots].mean() / leaves.mean(), td[slots].mean() / td.mean()
    assert leaf_ratio > 1.5, f"drawn items' mean priority is {leaf_ratio:.3f} x the buffer's"
    assert td_ratio > 1.2, f"drawn items' mean |TD| is {td_ratio:.3f} x the buffer's"
    return leaf_ratio, td_ratio


def check_sampler_is_uniform(trainer, state):
    slots = drawn_slots(trainer, state)
    td = td_abs(trainer, state)
    td_ratio = td[slots].mean() / td.mean()
    assert 0.9 < td_ratio < 1.1, f"uniform replay's drawn items have {td_ratio:.3f} x the buffer's mean |TD|"
    return td_ratio


# ----------------------------------------------------------------------------
# The tests.


def test_parameter_noise_perturbs_the_actions_taken_by_about_delta(runs):
    trainer, state = runs("adaptive", True)
    check_parameter_noise_reaches_the_actions(trainer, state)
    check_sigma_adapted_to_delta(trainer, state)
    check_clean_actions(*runs("none", False))


def test_action_noise_perturbs_the_actions_taken_by_about_sigma(runs):
    check_action_noise_reaches_the_actions(*runs("gaussian", True))
    check_clean_actions(*runs("none", False))


def test_prioritized_replay_refreshes_priorities_from_td_and_samples_by_them(runs):
    trainer, state = runs("gaussian", True)
    check_priorities_come_from_td(trainer, state)
    check_sampler_prefers_high_priority(trainer, state)


def test_uniform_replay_samples_items_of_average_td(runs):
    check_sampler_is_uniform(*runs("none", False))


# Planted bugs: each must make its check fail.


def _exploration_with(kind, **changes):
    original = noise_lib.KINDS[kind]
    return lambda **kw: original(**kw)._replace(**{k: v(original(**kw), kw) for k, v in changes.items()})


def _clean_act(exploration, kw):
    return lambda state, key, params, obs, hp: (kw["actor_apply"](params, obs), state)


@pytest.mark.parametrize("kind, check", [("adaptive", check_parameter_noise_reaches_the_actions),
                                         ("gaussian", check_action_noise_reaches_the_actions)])
def test_noise_checks_catch_an_act_that_ignores_the_noise(kind, check, monkeypatch):
    monkeypatch.setitem(noise_lib.KINDS, kind, _exploration_with(kind, act=_clean_act))
    with pytest.raises(AssertionError):
        check(*train(kind, True))


def test_adaptation_check_catches_a_sigma_that_never_adapts(monkeypatch):
    monkeypatch.setitem(noise_lib.KINDS, "adaptive",
                        _exploration_with("adaptive", adapt=lambda exploration, kw: lambda state, *_: state))
    with pytest.raises(AssertionError):
        check_sigma_adapted_to_delta(*train("adaptive", True))


def test_replay_checks_catch_a_learner_that_never_updates_priorities(monkeypatch):
    make_buffer = train_lib.make_buffer
    monkeypatch.setattr(train_lib, "make_buffer",
                        lambda cfg, hp: make_buffer(cfg, hp)._replace(update=lambda state, indices, td: state))
    trainer, state = train("gaussian", True)
    with pytest.raises(AssertionError):
        check_priorities_come_from_td(trainer, state)
    with pytest.raises(AssertionError):
        check_sampler_prefers_high_priority(trainer, state)


def test_replay_checks_catch_priorities_that_do_not_come_from_td(monkeypatch):
    make_buffer = train_lib.make_buffer

    def random_priorities(cfg, hp):
        buffer = make_buffer(cfg, hp)
        def update(state, indices, td):
            key = jax.random.fold_in(jax.random.PRNGKey(5), state.insert_pos + jnp.sum(indices))
            return buffer.update(state, indices, jax.random.uniform(key, td.shape))
        return buffer._replace(update=update)
    monkeypatch.setattr(train_lib, "make_buffer", random_priorities)
    trainer, state = train("gaussian", True)
    with pytest.raises(AssertionError, match="do not rank items"):
        check_priorities_come_from_td(trainer, state)

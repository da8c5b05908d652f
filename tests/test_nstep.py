"""n-step transitions against a plain loop over each env's step sequence."""

import jax
import numpy as np
import pytest

import pddpg_jax as pj
from helpers import small_config
from pddpg_jax import nstep

E, T, OBS, GAMMA = 3, 14, 2, 0.9


def reference(steps: dict, env: int, t: int, n: int) -> dict:
    """The n-step transition of env's step t: sum rewards until n steps or the episode's end."""
    reward = 0.0
    for k in range(n):
        reward += GAMMA ** k * steps["reward"][t + k, env]
        if steps["done"][t + k, env] or k == n - 1:
            break
    last = t + k
    return {"obs": steps["obs"][t, env], "action": steps["action"][t, env], "reward": reward,
            "next_obs": steps["next_obs"][last, env], "terminated": steps["terminated"][last, env],
            "discount": GAMMA ** (k + 1)}


@pytest.mark.parametrize("n", [1, 3, 5])
def test_every_full_window_emits_the_oldest_steps_n_step_transition(n):
    rng = np.random.default_rng(n)
    done = np.zeros((T, E), np.float32)
    done[[2, 3, 9], [0, 0, 0]] = 1  # two episodes ending a step apart, and one later
    done[[6, 12], [1, 1]] = 1
    truncated = np.zeros((T, E), np.float32)
    truncated[9, 0] = truncated[12, 1] = 1  # time limits: done, not terminated
    steps = {"obs": rng.normal(size=(T, E, OBS)).astype(np.float32), "action": rng.normal(size=(T, E, 1)).astype(np.float32),
             "reward": rng.normal(size=(T, E)).astype(np.float32), "next_obs": rng.normal(size=(T, E, OBS)).astype(np.float32),
             "terminated": done * (1 - truncated), "done": done}
    window = nstep.init(jax.tree.map(lambda x: x[0, 0], steps), n, E)
    push, emit = jax.jit(nstep.push), jax.jit(nstep.emit)
    emitted = 0
    for i in range(T):
        window = push(window, jax.tree.map(lambda x: x[i], steps))
        assert bool(nstep.full(window)) == (i >= n - 1)
        if not nstep.full(window):
            continue
        got = emit(window, GAMMA)
        for env in range(E):
            want = reference(steps, env, i - n + 1, n)
            for key, value in want.items():
                np.testing.assert_allclose(got[key][env], value, rtol=1e-6, atol=1e-6, err_msg=f"{key}, env {env}, step {i}")
        emitted += 1
    assert emitted == T - n + 1


def test_n_step_training_stores_n_step_transitions_and_learns_from_their_discount():
    cfg = small_config("gaussian", total_steps=160, iterations_per_chunk=10)
    gamma = 0.95
    cfg = cfg.replace(agent={"n_step": 3, "gamma": gamma})
    state, m = jax.jit(pj.make_trainer(cfg).train)(jax.random.PRNGKey(0))
    stored = int(state.replay.size)
    assert stored == (160 // 8 - 2) * 8  # the first n - 1 steps of each env emit nothing
    discount = np.asarray(state.replay.storage["discount"])[:stored]
    # fast's episodes last 12 steps: most transitions span 3 steps, those near an episode's end fewer
    spans = [np.isclose(discount, gamma ** m) for m in (1, 2, 3)]
    assert np.all(np.any(spans, axis=0)) and np.mean(spans[2]) > 0.5
    assert np.any(spans[0]) and np.any(spans[1])
    assert int(state.updates) > 0 and np.all(np.isfinite(m["critic_loss"][1:]))

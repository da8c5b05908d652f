"""Each observation stored once (pddpg_jax.obs_once): every buffer, fed the same transitions and keys,
gives exactly the batches, slots, weights and priorities of the layout that stores next_obs in every
slot, across episode ends, time limits, wrap-around and a checkpoint round trip."""
import dataclasses
import functools

import flax.struct
import jax
import numpy as np
import pytest

import pddpg_jax as pj
from helpers import small_config
from pddpg_jax import checkpoint, obs_once, replay
from pddpg_jax import train as train_lib

KINDS = ["uniform", "cumsum", "blocks"]
NUM_ENVS, CAPACITY, OBS = 3, 20, 2  # 20 is not a multiple of 3: a stream's slots move round the ring
EXAMPLE = {"obs": np.zeros(OBS, np.float32), "action": np.zeros(1, np.float32), "reward": np.zeros((), np.float32),
           "next_obs": np.zeros(OBS, np.float32), "terminated": np.zeros((), np.float32)}


@functools.cache
def jitted(kind, **layout):
    if kind == "uniform":
        buf = replay.uniform(CAPACITY, **layout)
    else:
        buf = replay.prioritized(CAPACITY, method=kind, **layout)
    return buf._replace(init=jax.jit(buf.init), add=jax.jit(buf.add), update=jax.jit(buf.update),
                        sample=jax.jit(buf.sample, static_argnums=2))


def env_steps(steps, seed=0, time_limit=4):
    """`steps` steps of NUM_ENVS envs with auto-reset: episodes end by termination (often after 1 or 2
    steps) or at the time limit; a reset obs never equals the final one, except in the sign of a zero."""
    rng = np.random.default_rng(seed)
    obs, age = rng.standard_normal((NUM_ENVS, OBS)).astype(np.float32), np.zeros(NUM_ENVS, int)
    for t in range(steps):
        final = rng.standard_normal((NUM_ENVS, OBS)).astype(np.float32)
        age += 1
        terminated = (rng.random(NUM_ENVS) < 0.3) | (t == 5) * (np.arange(NUM_ENVS) == 1)
        done = terminated | (age >= time_limit)
        reset = rng.standard_normal((NUM_ENVS, OBS)).astype(np.float32)
        if t == 5:  # the final obs and the next episode's first differ only in the sign of a zero
            final[1, 0], reset[1] = -0.0, final[1]
            reset[1, 0] = 0.0
        yield {"obs": obs, "action": rng.uniform(-1, 1, (NUM_ENVS, 1)).astype(np.float32),
               "reward": rng.standard_normal(NUM_ENVS).astype(np.float32), "next_obs": final,
               "terminated": terminated.astype(np.float32)}
        obs = np.where(done[:, None], reset, final)
        age = np.where(done, 0, age)


@flax.struct.dataclass
class Saved:  # what checkpoint.save takes: a state with a replay field
    replay: object
    step: jax.Array


def round_trip(state, directory):
    mgr = checkpoint.manager(str(directory), keep=1)
    checkpoint.save(mgr, 1, Saved(state, np.int32(1)))
    restored, _, has_buffer = checkpoint.restore(mgr, jax.eval_shape(lambda: Saved(state, np.int32(1))), 1)
    assert has_buffer
    return restored.replay


def assert_same(a, b, what):
    """Equal pytrees, bit for bit."""
    assert jax.tree.structure(a) == jax.tree.structure(b), what
    for (path, x), y in zip(jax.tree_util.tree_flatten_with_path(a)[0], jax.tree.leaves(b)):
        x, y = np.asarray(x), np.asarray(y)
        if x.dtype.kind == "f":  # the bits: -0.0 is not 0.0, a NaN equals itself
            x, y = x.view(f"u{x.dtype.itemsize}"), y.view(f"u{y.dtype.itemsize}")
        np.testing.assert_array_equal(x, y, err_msg=f"{what}{jax.tree_util.keystr(path)}")


read_all = jax.jit(lambda state: replay.transitions(state, np.arange(CAPACITY)))


@pytest.mark.parametrize("kind", KINDS)
def test_batches_equal_the_twice_storing_buffers(kind, tmp_path):
    twice = jitted(kind)
    once = jitted(kind, stride=NUM_ENVS, final_rows=12)
    s_twice, s_once = twice.init(EXAMPLE), once.init(EXAMPLE)
    assert "next_obs" not in s_once.storage
    rng = np.random.default_rng(1)
    for t, step in enumerate(env_steps(40)):  # 120 transitions: six times round the ring
        s_twice, s_once = twice.add(s_twice, step), once.add(s_once, step)
        if t == 17:  # resume from a checkpoint of the new layout, mid-way
            s_once = round_trip(s_once, tmp_path / "ckpt")
        # every stored transition, read back
        stored = lambda state: jax.tree.map(lambda x: x[: int(s_twice.size)], read_all(state))
        assert_same(stored(s_twice), stored(s_once), f"step {t}: ")
        key, beta = jax.random.PRNGKey(t), np.float32(0.4 + 0.01 * t)
        (b1, i1, w1), (b2, i2, w2) = twice.sample(s_twice, key, 8, beta), once.sample(s_once, key, 8, beta)
        assert_same(b1, b2, f"step {t} batch: ")
        assert_same((i1, w1), (i2, w2), f"step {t} slots, weights: ")
        td = rng.standard_normal(8).astype(np.float32)
        s_twice, s_once = twice.update(s_twice, i1, td), once.update(s_once, i2, td)
        if kind != "uniform":
            assert_same(s_twice.priorities, s_once.priorities, f"step {t} priorities: ")
            assert_same(s_twice.max_priority, s_once.max_priority, f"step {t} max priority: ")
    assert int(s_once.next_obs.lost) == 0
    assert int(np.sum(np.asarray(s_once.next_obs.final_of) >= 0)) > 3  # episode ends were kept apart


def test_adds_of_any_size_read_back_exactly():
    # The env steps' transitions in write order, added 1 to 19 at a time: fewer than the stride, more
    # (a transition and its successor in one add) and nearly the capacity (an add that overwrites the
    # slots whose successors it writes).
    flat = [jax.tree.map(lambda x: x[j], step) for step in env_steps(40) for j in range(NUM_ENVS)]
    twice, once = jitted("uniform"), jitted("uniform", stride=NUM_ENVS, final_rows=12)
    s_twice, s_once = twice.init(EXAMPLE), once.init(EXAMPLE)
    start = 0
    for count in [1, 4, 7, 2, 19, 5, 3, 19, 1, 6, 2, 8, 19, 5, 3, 7, 8]:
        chunk = jax.tree.map(lambda *x: np.stack(x), *flat[start:start + count])
        start += count
        s_twice, s_once = twice.add(s_twice, chunk), once.add(s_once, chunk)
        stored = lambda state: jax.tree.map(lambda x: x[: int(s_twice.size)], read_all(state))
        assert_same(stored(s_twice), stored(s_once), f"after {start} transitions: ")
    assert start == len(flat) - 1 and int(s_once.next_obs.lost) == 0


def test_overwritten_final_obs_are_counted_and_the_rest_still_exact():
    # One stream whose every step ends an episode, 2 rows for its final observations.
    twice, once = jitted("uniform"), jitted("uniform", stride=1, final_rows=2)
    s_twice, s_once = twice.init(EXAMPLE), once.init(EXAMPLE)
    rng = np.random.default_rng(2)
    for _ in range(6):
        step = {k: rng.standard_normal((1, *v.shape)).astype(np.float32) for k, v in EXAMPLE.items()}
        s_twice, s_once = twice.add(s_twice, step), once.add(s_once, step)
    # slots 0..4 each needed a row, 2 exist: the 3 oldest were overwritten while stored
    assert int(replay.lost_final_obs(s_once)) == 3
    a, b = replay.transitions(s_twice, np.arange(6)), replay.transitions(s_once, np.arange(6))
    assert_same(a["next_obs"][3:], b["next_obs"][3:], "kept rows and the pending one")
    assert_same(a["obs"], b["obs"], "obs")


def test_trainer_runs_bitwise_as_with_next_obs_in_every_slot(monkeypatch):
    cfg = small_config("gaussian", total_steps=240, iterations_per_chunk=30)  # 30 steps per env: two time limits
    cfg = dataclasses.replace(cfg, replay=dataclasses.replace(cfg.replay, capacity=128))  # 16 per env: wraps
    run = lambda trainer: jax.jit(trainer.run_chunk)(trainer.init(jax.random.PRNGKey(0)))  # one chunk, no eval
    state, metrics = run(pj.make_trainer(cfg))
    assert state.replay.next_obs is not None and "next_obs" not in state.replay.storage
    assert int(np.sum(np.asarray(state.replay.next_obs.final_of) >= 0)) >= cfg.train.num_envs
    assert int(metrics["replay_lost_final_obs"]) == 0
    monkeypatch.setattr(train_lib, "buffer_layout", lambda cfg: {})
    ref_state, ref_metrics = run(pj.make_trainer(cfg))
    assert ref_state.replay.next_obs is None
    assert int(state.updates) > 0
    assert_same(ref_state.agent, state.agent, "agent")
    assert_same(ref_state.replay.priorities, state.replay.priorities, "priorities")
    assert_same(ref_metrics["critic_loss"], metrics["critic_loss"], "critic_loss")


@pytest.mark.parametrize("make, match", [
    (lambda: replay.uniform(8, stride=0), r"stride must be None or an int in \[1, 8\], got 0"),
    (lambda: replay.prioritized(8, stride=9), r"stride must be None or an int in \[1, 8\], got 9"),
    (lambda: replay.uniform(8, final_rows=3), r"final_rows=3 needs a stride"),
    (lambda: replay.uniform(8, stride=2).init({"obs": np.zeros(2)}), r"'obs' and 'next_obs' of one shape"),
])
def test_layout_errors(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_rows_for_counts_one_row_per_every_slots_and_one_per_env():
    assert obs_once.rows_for(1_000_000, 80, 10) == 100_080
    assert obs_once.rows_for(20, 3, 3) == 10

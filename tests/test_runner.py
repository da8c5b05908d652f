"""runner.Loop, the host loop of every command and experiment, on a stand-in trainer (no JAX program):
its evaluation, checkpoint and stop schedule, the two-stage stop, the finiteness check per run."""
import os
import signal
import subprocess
import time

import numpy as np
import pytest

import jax
from pddpg_jax import runner, stopping
from pddpg_jax.config import Config

STEPS_PER_CHUNK = 40  # num_envs x iterations_per_chunk
CFG = Config(env="fast", train=dict(num_envs=4, iterations_per_chunk=10, total_steps=10 * STEPS_PER_CHUNK,
                                    learning_starts=40, eval_every_chunks=4))


def stand_in(runs=None, poison_at=None, on_chunk=None):
    """run_chunk of a trainer whose state is its env step count; `poison_at`: (steps, run) whose loss is NaN."""
    shape = () if runs is None else (runs,)

    def run_chunk(steps):
        steps = steps + STEPS_PER_CHUNK
        loss = np.zeros(shape)
        if poison_at and np.max(steps) >= poison_at[0]:
            loss[poison_at[1]] = np.nan
        if on_chunk:
            on_chunk(int(np.max(steps)))
        return steps, {"env_steps": np.full(shape, steps), "finite": np.ones(shape, bool), "critic_loss": loss,
                       "actor_loss": np.zeros(shape), "trained": np.ones(shape, bool)}
    return run_chunk


def evaluate(steps, key):
    return {"eval_return": np.full(np.shape(key)[:-1], float(steps))}


def loop(**kwargs):
    seen = []
    kwargs.setdefault("sinks", [seen.append])
    return runner.Loop(CFG, kwargs.pop("run_chunk", stand_in()), evaluate, jax.random.PRNGKey(0), **kwargs), seen


def test_evaluations_come_when_due_and_checkpoints_every_n_steps_and_at_the_end():
    saved = []
    lp, seen = loop(save=lambda state, steps: saved.append(steps), checkpoint_every=3 * STEPS_PER_CHUNK)
    state, end = lp.run(0)
    assert end == runner.Outcome("done", 400, 400) and state == 400
    assert [c.index for c in seen if c.evaluated] == [3, 7, 9]  # every 4th chunk, and the last
    assert saved == [120, 240, 360, 400]
    assert all(c.metrics["wall_time"] >= 0 and c.metrics["env_steps_per_s"] > 0 for c in seen)


def test_a_resumed_loop_starts_at_its_chunk():
    lp, seen = loop()
    state, end = lp.run(200, start_chunk=5)
    assert [c.steps for c in seen] == [240, 280, 320, 360, 400] and end.kind == "done"


def test_a_first_stop_ends_after_the_chunk_with_a_checkpoint(capsys):
    saved = []
    lp, seen = loop(save=lambda state, steps: saved.append(steps))
    lp.run_chunk = stand_in(on_chunk=lambda steps: steps == 120 and lp.on_stop(signal.SIGTERM))
    state, end = lp.run(0)
    assert end == runner.Outcome("stopped", 120, 120, signum=signal.SIGTERM)
    assert saved == [120] and len(seen) == 3
    assert capsys.readouterr().out == ("SIGTERM: stopping after this chunk, with a checkpoint (again: stop at once, "
                                       "without one)\n")


def test_a_second_stop_ends_the_process_at_once_after_the_callers_last_words(monkeypatch):
    words = []
    monkeypatch.setattr(stopping, "exit_now", lambda signum: (_ for _ in ()).throw(SystemExit(stopping.exit_code(signum))))
    lp, _ = loop(save=lambda state, steps: None, at_once=words.append)
    lp.on_stop(signal.SIGINT)
    with pytest.raises(SystemExit) as stop:
        lp.on_stop(signal.SIGINT)
    assert stop.value.code == 130 and words == ["SIGINT again: stopped at once, without a checkpoint"]


def test_a_stop_after_the_loop_has_ended_is_at_once(monkeypatch):
    words = []
    monkeypatch.setattr(stopping, "exit_now", lambda signum: (_ for _ in ()).throw(SystemExit(stopping.exit_code(signum))))
    lp, _ = loop(at_once=words.append)
    lp.run(0)
    with pytest.raises(SystemExit) as stop:
        lp.on_stop(signal.SIGTERM)
    assert stop.value.code == 143 and words == ["SIGTERM: stopped at once"]


def test_a_deadline_stops_after_the_chunk_and_evaluates_it_when_asked():
    for asked in (False, True):
        lp, seen = loop(deadline=time.perf_counter(), evaluate_at_deadline=asked)
        _, end = lp.run(0)
        assert end.kind == "deadline" and end.steps == 40 and [c.evaluated for c in seen] == [asked]


def test_a_non_finite_loss_names_the_runs_and_nothing_after_it_is_logged():
    keys = jax.random.split(jax.random.PRNGKey(0), 3)
    seen = []
    lp = runner.Loop(CFG, stand_in(runs=3, poison_at=(160, 1)), evaluate, keys, sinks=[seen.append])
    _, end = lp.run(np.zeros(3, int))
    assert end.kind == "nonfinite" and end.steps == 160 and end.bad == (1,)
    assert [c.steps for c in seen] == [40, 80, 120]


def test_runs_side_by_side_get_their_own_evaluation_keys():
    keys = jax.random.split(jax.random.PRNGKey(0), 3)
    got = []
    lp = runner.Loop(CFG, stand_in(runs=3), lambda state, k: got.append(np.asarray(k)) or {"eval_return": state},
                     keys, sinks=[])
    lp.run(np.zeros(3, int))
    first = got[0]
    assert first.shape == (3, 2) and len({tuple(k) for k in first}) == 3
    np.testing.assert_array_equal(first[1], jax.random.fold_in(keys[1], 3))


def test_two_stops_are_two_calls_even_while_the_main_thread_is_in_c():
    """While the main thread is inside a long C call (a compile; here sums), Python runs its handler once for
    several signals; Stops' watcher thread reads one byte per delivery, so a second Ctrl-C stops at once."""
    seen = []
    with stopping.Stops(lambda signum, frame: seen.append(signum)):
        killer = subprocess.Popen(["sh", "-c", f"sleep 0.05; kill -TERM {os.getpid()}; sleep 0.2; "
                                               f"kill -TERM {os.getpid()}"])
        while killer.poll() is None:
            sum(range(20_000_000))  # C, where Python runs no signal handler
        deadline = time.perf_counter() + 5
        while len(seen) < 2 and time.perf_counter() < deadline:
            time.sleep(0.01)
    assert seen == [signal.SIGTERM, signal.SIGTERM]

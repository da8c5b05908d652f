"""The host loop that every command and experiment runs: a jitted chunk on the device, then, between
chunks, the finiteness check, an evaluation when due, the log sinks, a checkpoint when due, and a stop
(a signal or a deadline) honoured after the chunk.

    programs = runner.jit_programs(trainer)            # or over_runs=True: seeds vmapped
    loop = runner.Loop(cfg, programs.run_chunk, programs.evaluate, eval_key, sinks=[log_row])
    state, outcome = loop.run(programs.init(key))

One state, or many runs side by side (a vmapped trainer or a grid): the metrics then carry a leading run
axis, and so do the evaluation keys. Stops come in two stages (`Loop.on_stop`, for `stopping.Stops`): the
first asks for a stop after the current chunk (with a checkpoint where the loop saves them); a second
stops at once. The loop writes nothing itself: sinks, `save` and `at_once` are the caller's.
"""
from __future__ import annotations

import dataclasses
import math
import signal
import sys
import time
from typing import Any, Callable, NamedTuple, Sequence

import jax
import numpy as np

from pddpg_jax import stopping
from pddpg_jax.config import Config


class Programs(NamedTuple):
    init: Callable
    run_chunk: Callable  # donates its state
    evaluate: Callable


def jit_programs(trainer, over_runs: bool = False) -> Programs:
    """The trainer's three programs jitted, run_chunk with its state donated (the replay is updated in
    place); over_runs: vmapped over a leading run axis of keys and hyperparameters (seeds side by side)."""
    over = jax.vmap if over_runs else (lambda f: f)
    return Programs(jax.jit(over(trainer.init)), jax.jit(over(trainer.run_chunk), donate_argnums=0),
                    jax.jit(over(trainer.evaluate)))


def rounding_note(cfg: Config) -> str | None:
    """The line saying how train.total_steps was rounded up to whole chunks (None if it was not)."""
    t = cfg.train
    run_steps = cfg.num_iterations * t.num_envs
    if run_steps == t.total_steps:
        return None
    chunks = f"{cfg.num_chunks:,} chunk{'s' if cfg.num_chunks > 1 else ''}"
    return (f"train.total_steps={t.total_steps:,} is rounded up to {run_steps:,} env steps = {chunks} of "
            f"{t.num_envs * t.iterations_per_chunk:,} (train.num_envs x train.iterations_per_chunk)")


def wait_for(tree, poll: float = 0.05):
    """`tree` once computed. Waits in short sleeps rather than inside XLA, so that Python runs a
    signal handler at once (a blocking wait would hold a Ctrl-C until the chunk ends)."""
    leaves = [x for x in jax.tree.leaves(tree) if hasattr(x, "is_ready")]
    while not all(x.is_ready() for x in leaves):
        time.sleep(poll)
    return tree


class Chunk(NamedTuple):
    """What the sinks see after each chunk."""
    index: int
    steps: int            # env steps per run so far
    metrics: dict         # host values, with env_steps_per_s, wall_time and, when evaluated, the eval metrics
    evaluated: bool
    state: Any


class Outcome(NamedTuple):
    """How the loop ended: "done", "stopped" (a signal: `signum`), "deadline", or "nonfinite" (`bad`: the
    indices of the runs, [0] for a single one). `saved`: env steps of the last checkpoint (None: none)."""
    kind: str
    steps: int
    saved: int | None = None
    signum: int | None = None
    bad: tuple = ()


def finite_runs(metrics: dict) -> np.ndarray:
    """Per run (or a 0-d array for one): parameters and losses all finite."""
    ok = np.asarray(metrics["finite"], bool)
    for loss in ("critic_loss", "actor_loss"):
        if loss in metrics:
            ok = ok & np.isfinite(np.asarray(metrics[loss], float))
    return ok


@dataclasses.dataclass
class Loop:
    cfg: Config
    run_chunk: Callable
    evaluate: Callable | None
    eval_key: Any                      # a key, or one per run (a leading run axis)
    sinks: Sequence[Callable[[Chunk], None]] = ()
    save: Callable[[Any, int], None] | None = None   # save(state, steps): a checkpoint
    checkpoint_every: int = 0          # env steps between checkpoints (0: only at the end and at a stop)
    deadline: float = math.inf         # time.perf_counter() after which the run stops (saved)
    evaluate_at_deadline: bool = False  # also evaluate the chunk the deadline ends the run at
    t0: float | None = None            # wall_time's zero (default: when run() starts)
    progress: Any = None               # a progress.Progress, stopped before a stop's last words
    on_first_chunk: Callable[[], None] | None = None
    at_once: Callable[[str], None] | None = None  # a second stop's last words (then the process ends)
    stop_signal: int | None = dataclasses.field(default=None, init=False)
    ended: bool = dataclasses.field(default=False, init=False)

    def __post_init__(self):
        key = self.eval_key
        data = jax.random.key_data(key) if jax.dtypes.issubdtype(key.dtype, jax.dtypes.prng_key) else key
        self.fold = jax.random.fold_in if np.ndim(data) == 1 else jax.vmap(jax.random.fold_in, in_axes=(0, None))

    def run(self, state, start_chunk: int = 0, stops: stopping.Stops | None = None, saved: int | None = None):
        """Chunks from `start_chunk` to the end or a stop: (state, Outcome). With `stops`, its handler becomes
        this loop's two-stage one once the first chunk has ended (before it, the caller's stays)."""
        cfg = self.cfg
        steps_per_chunk = cfg.train.num_envs * cfg.train.iterations_per_chunk
        last_saved = start_chunk * steps_per_chunk
        t0 = time.perf_counter() if self.t0 is None else self.t0
        steps = last_saved
        try:
            for chunk in range(start_chunk, cfg.num_chunks):
                tc = time.perf_counter()
                state, metrics = self.run_chunk(state)
                metrics = jax.device_get(wait_for(metrics))
                steps = int(np.asarray(metrics["env_steps"]).flat[0])
                ok = finite_runs(metrics)
                if not ok.all():
                    return state, Outcome("nonfinite", steps, saved, bad=tuple(np.flatnonzero(~ok.reshape(-1))))
                if chunk == start_chunk:
                    if self.on_first_chunk is not None:
                        self.on_first_chunk()
                    if stops is not None:
                        stops.on_stop = self.on_stop
                shape = np.shape(metrics["env_steps"])
                # This chunk's training alone: evaluation and checkpoints are not in it (wall_time has them).
                metrics["env_steps_per_s"] = np.full(shape, steps_per_chunk / (time.perf_counter() - tc))
                last = chunk == cfg.num_chunks - 1
                out_of_time = time.perf_counter() > self.deadline
                evaluated = self.evaluate is not None and (
                    bool(cfg.evaluation_due(chunk)) or (out_of_time and self.evaluate_at_deadline))
                if evaluated:
                    metrics.update(jax.device_get(self.evaluate(state, self.fold(self.eval_key, chunk))))
                metrics["wall_time"] = np.full(shape, time.perf_counter() - t0)
                for sink in self.sinks:
                    sink(Chunk(chunk, steps, metrics, evaluated, state))
                stopping_now = not last and (self.stop_signal is not None or out_of_time)
                if self.save is not None and (last or stopping_now or (
                        self.checkpoint_every and steps - last_saved >= self.checkpoint_every)):
                    self.save(state, steps)
                    last_saved = saved = steps
                if stopping_now:
                    if self.stop_signal is not None:
                        return state, Outcome("stopped", steps, saved, signum=self.stop_signal)
                    return state, Outcome("deadline", steps, saved)
            return state, Outcome("done", steps, saved)
        finally:
            self.ended = True

    def on_stop(self, signum: int, frame=None):
        """A stop signal while chunks run: the first asks for a stop after this chunk; a second, or one after
        the loop has ended, stops at once (the caller's `at_once` says where that leaves the run)."""
        name = signal.Signals(signum).name
        if self.stop_signal is None and not self.ended:
            self.stop_signal = signum
            kept = ", with a checkpoint (again: stop at once, without one)" if self.save else " (again: stop at once)"
            print(f"{name}: stopping after this chunk{kept}", flush=True)
            return
        if self.progress is not None:
            self.progress.stop()
        what = f"{name} again: stopped at once" if self.stop_signal is not None else f"{name}: stopped at once"
        if self.at_once is not None:
            self.at_once(what + (", without a checkpoint" if self.stop_signal is not None and self.save else ""))
        else:
            print(what, file=sys.__stderr__, flush=True)
        stopping.exit_now(signum)

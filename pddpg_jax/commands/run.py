"""The command line: `python -m pddpg_jax.run env=ant noise=adaptive [key=value ...]`.

Lifecycle: resolve and validate the config (bad input: one line, exit 2, nothing written), build
the programs and check that the training state fits the device's memory, create the run directory
(or reopen it with `resume=<run dir>`), then loop `run_chunk` on device and, between chunks, log
metrics, evaluate, checkpoint and update the progress display. A SIGINT/SIGTERM before the first
chunk has ended stops at once (building and compiling are all it loses), removing what a new run
wrote; after it, the first one says at once that the run stops after the current chunk with a
checkpoint, and a second one stops at once, without a checkpoint (resume continues from the last
one). Each exits with 128 + the signal's number: 130 for SIGINT, 143 for SIGTERM (stopping.py says
why never by KeyboardInterrupt). A non-finite loss or parameter stops the run keeping the last good
checkpoint (exit 3).
"""
from __future__ import annotations

import pddpg_jax.guard  # noqa: F401  first: a bad environment (MUJOCO_GL) is one line, not a traceback

import contextlib
import datetime
import os
import signal
import sys
import time

import jax
import yaml

from pddpg_jax import env_registry, rundir, stopping  # the rest (checkpoint, train: seconds of imports) once the
# input is good
from pddpg_jax.cli_config import RunOptions, UsageError, help_text, parse, resume_config, resume_of
from pddpg_jax.config import Config
from pddpg_jax.runner import rounding_note

EXIT_USAGE, EXIT_NONFINITE, EXIT_INTERRUPTED, EXIT_IO = 2, 3, 130, 1  # EXIT_INTERRUPTED: SIGINT's (SIGTERM: 143)


class RunError(Exception):
    """A failure the user can act on (unwritable directory, full disk): printed as one line."""

    def __init__(self, message: str, code: int = EXIT_IO):
        super().__init__(message)
        self.code = code


def main(argv: list[str] | None = None, trainer_hook=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if "--help" in argv or "-h" in argv:
        return print_for_a_pipe(help_text())
    if "--list-envs" in argv:
        return print_for_a_pipe("\n".join(env_registry.names()))
    with stopping.Stops() as stops:  # from the first moment: a stop while starting is one line, never a crash
        return _main(argv, trainer_hook, stops)


def print_for_a_pipe(text: str) -> int:
    """Prints `text`; a reader that stops early (`| head`) is no error (exit 0, no BrokenPipeError)."""
    try:
        print(text, flush=True)
    except BrokenPipeError:
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # Python's exit flush must not fail again
    return 0


def _main(argv: list[str], trainer_hook, stops: stopping.Stops) -> int:
    print_only = "--print-config" in argv
    overrides = [a for a in argv if a != "--print-config"]
    try:
        resume = resume_of(overrides)
        if resume:
            cfg, run_opts, resolved = resume_config(resume, overrides)
        else:
            cfg, run_opts, _, resolved = parse(overrides)
    except UsageError as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_USAGE
    if print_only:
        print(yaml.safe_dump(resolved, sort_keys=False), end="")
        return 0
    session = Session(cfg, run_opts, resolved, resume, stops, trainer_hook)
    try:
        rundir.check_usable(session.dir, new=not resume)  # before the seconds of building below
    except rundir.RunDirError as e:
        print(f"error: {e}", file=sys.stderr)
        return e.code
    note = rounding_note(cfg)
    if note:
        print(note, flush=True)
    try:
        return session.run()
    except (RunError, rundir.RunDirError) as e:
        print(f"error: {e}", file=sys.stderr)
        return e.code


class Session:
    """One invocation: start or resume a run, loop over its chunks, finish."""

    def __init__(self, cfg: Config, opts: RunOptions, resolved: dict, resume: str | None, stops: stopping.Stops,
                 trainer_hook=None):
        self.cfg, self.opts, self.resolved, self.resume = cfg, opts, resolved, resume
        self.trainer_hook = trainer_hook  # tests wrap the trainer (e.g. to inject a NaN)
        now = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
        self.dir = resume or opts.dir or rundir.default_path(cfg, now)
        self.steps_per_chunk = cfg.train.num_envs * cfg.train.iterations_per_chunk
        self.made_dir = self.owns_dir = False  # what a stop while starting removes (new runs only)
        self.stops = stops
        stops.on_stop = self.stop_while_starting  # until the first chunk has ended (then the loop's own)

    def run(self) -> int:
        self.build()
        # Only now: bad input above must leave nothing behind.
        if self.resume:
            self.lock = rundir.lock(self.dir)
        else:
            self.made_dir = not os.path.isdir(self.dir)
            self.owns_dir = True
            try:
                self.lock = rundir.create(self.dir, self.resolved)
            except BaseException:
                self.owns_dir = False  # refused (someone's directory) or unwritable: not ours to remove
                raise
        with self.lock:  # no other run may write this directory until this one ends (.lock removed at the end)
            state, start_chunk = self.start_or_resume()
            try:
                state, code = self.loop(state, start_chunk)
            except OSError as e:
                raise RunError(f"writing to {self.dir!r} failed: {e.strerror or e}") from None
            finally:
                self.log.close()
            if code != EXIT_NONFINITE:  # done, or stopped by a signal
                self.plot()
            if code == 0:
                self.finish(state)
            return code

    def stop_while_starting(self, signum, frame):
        """A stop before the first chunk has ended: at once (only building and compiling are lost). A new
        run's directory is removed, so that the same run.dir is accepted again; a resumed one keeps its
        checkpoints (its session is recorded only after its first chunk)."""
        if getattr(self, "progress", None) is not None:
            self.progress.stop()
        if self.resume:
            if getattr(self, "lock", None) is not None:
                self.lock.release()
            left = f"resume={self.dir} continues the run"
        else:
            if self.owns_dir:
                rundir.remove_unstarted(self.dir, self.made_dir)
            left = "nothing was written"
        stopping.stop_at_once(signum, f"stopped while starting, before the first chunk; {left}")

    def first_chunk_done(self):
        """From here a stop is one of a run under way: after this chunk, with a checkpoint (runner.Loop)."""
        if self.resume:
            rundir.record_session(self.dir)  # a new run's create recorded its first

    def build(self):
        """The trainer and its jitted programs (sharded over the devices if there are several)."""
        import pddpg_jax as pj

        trainer = pj.make_trainer(self.cfg)
        if self.trainer_hook is not None:
            trainer = self.trainer_hook(trainer)
        self.trainer = trainer
        self.run_chunk = jax.jit(trainer.run_chunk, donate_argnums=0)
        self.init, self.place = jax.jit(trainer.init), lambda state: state
        num_devices = self.opts.devices or jax.local_device_count()
        if num_devices > 1:  # one agent, its envs split over the devices
            from pddpg_jax.sharding import make_mesh, shard_envs
            try:
                self.init, self.run_chunk, self.place = shard_envs(trainer, make_mesh(num_devices))
            except ValueError as e:
                raise RunError(str(e), EXIT_USAGE) from None
        self.evaluate = jax.jit(trainer.evaluate)
        self.state_shape = jax.eval_shape(trainer.init, jax.random.PRNGKey(0))
        self.check_memory()
        self.floor_seconds = self.cost_on_a_cpu()

    def cost_on_a_cpu(self) -> float | None:
        """On a CPU, a floor on the run's time (cpu_cost), said in one line, before anything compiles,
        when it exceeds an hour; None elsewhere, and where even 1 GFLOP/s would take less than an hour."""
        from pddpg_jax import cpu_cost

        if jax.devices()[0].platform != "cpu":
            return None
        at_one_gflops = cpu_cost.floor_seconds(self.cfg, self.state_shape.agent, 1e9)
        if at_one_gflops is None or at_one_gflops < cpu_cost.ONE_HOUR:
            return None  # the measurement's fraction of a second is not worth it
        rate = cpu_cost.matmul_rate()
        seconds = cpu_cost.floor_seconds(self.cfg, self.state_shape.agent, rate)
        if seconds > cpu_cost.ONE_HOUR:
            print(cpu_cost.cost_note(self.cfg, seconds, rate), flush=True)
        return seconds

    def check_memory(self):
        """The training state (replay buffer, env states, perturbations...) must fit the device."""
        need = _nbytes(self.state_shape)
        free = available_memory(jax.local_devices()[0])
        if free is not None and need > free:
            buffer = _nbytes(self.state_shape.replay)
            raise RunError(f"the training state needs {need / 2**30:,.1f} GiB (replay buffer {buffer / 2**30:,.1f} GiB "
                           f"for replay.capacity={self.cfg.replay.capacity:,}) but {jax.local_devices()[0].platform} "
                           f"has {free / 2**30:,.1f} GiB available; lower replay.capacity or train.num_envs", EXIT_USAGE)

    def start_or_resume(self):
        """(state, first chunk to run): a fresh state, or the latest checkpoint's; opens the logs."""
        from pddpg_jax.metrics_log import MetricsLog

        cfg, opts = self.cfg, self.opts
        self.mgr = rundir.checkpoints(self.dir, opts.keep_checkpoints)
        from pddpg_jax.train import run_keys
        key, self.eval_key = run_keys(jax.random.PRNGKey(cfg.seed))
        self.wall_offset, start_chunk = 0.0, 0
        if self.resume and self.mgr.latest_step() is None:
            print(f"{self.dir} has no checkpoint yet: starting its run from the beginning", flush=True)
            self.log = MetricsLog(self.dir, opts.tensorboard, resume_from_step=0)
            state = self.init(key)
        elif self.resume:
            abstract = jax.eval_shape(self.trainer.init, key)
            state, step, has_buffer, unreadable = rundir.newest_intact(self.dir, self.mgr, abstract, move_aside=True)
            if unreadable:  # renamed: a manager that lists the checkpoints again
                self.mgr = rundir.checkpoints(self.dir, opts.keep_checkpoints)
            state = self.place(state)
            if not has_buffer:  # saved without buffer: refill from scratch (the run is no longer exact)
                state = state.replace(replay=self.init(key).replay)
            start_chunk = step // self.steps_per_chunk
            last = [r for r in rundir.rows(self.dir) if r["env_steps"] <= step]
            self.wall_offset = last[-1].get("wall_time", 0.0) if last else 0.0
            self.log = MetricsLog(self.dir, opts.tensorboard, resume_from_step=step)
            print(f"resuming {self.dir} from env step {step:,}"
                  + ("" if has_buffer else " (checkpoint without replay buffer: refilling it)"))
        else:
            state = self.init(key)
            self.log = MetricsLog(self.dir, opts.tensorboard)
        if not opts.quiet:
            kept = {"all": "in every checkpoint", "last": "in the newest checkpoint", "none": "not in checkpoints"}
            print(f"run directory: {self.dir}\nreplay buffer: {_nbytes(self.state_shape.replay) / 2**20:,.1f} MiB "
                  f"({kept[opts.save_buffer]}); {cfg.num_chunks} chunks of {self.steps_per_chunk:,} env steps "
                  f"on {jax.devices()[0].platform}", flush=True)
        return state, start_chunk

    def stopped_at_once(self, what: str):
        """A second stop's last words: where the run can continue from (then the loop ends the process)."""
        last = self.mgr.latest_step()
        where = (f"resume={self.dir} continues from env step {last:,}" if last is not None
                 else f"no checkpoint yet: resume={self.dir} starts the run over")
        # sys.__stderr__: a checkpoint being written holds sys.stderr back (checkpoint._orbax_quiet).
        print(f"{what}; {where}", file=sys.__stderr__, flush=True)
        self.lock.release()

    def loop(self, state, start_chunk: int):
        """Runs chunks until the end (0), a stop signal (130, 143) or a non-finite loss (3): (state, code)."""
        from pddpg_jax import checkpoint, runner
        from pddpg_jax.progress import Progress

        cfg, opts = self.cfg, self.opts
        start_steps = start_chunk * self.steps_per_chunk
        self.progress = progress = Progress(cfg.num_chunks * self.steps_per_chunk, start_steps, quiet=opts.quiet,
                                            floor_seconds=self.floor_seconds)
        last_good = self.mgr.latest_step()

        def log(chunk: runner.Chunk):
            m = chunk.metrics
            progress.update(chunk.steps, self.log.write(m, chunk.evaluated), trained=bool(m["trained"]))

        def save(state, steps):
            try:
                checkpoint.save(self.mgr, steps, state, opts.save_buffer)
            except checkpoint.WriteFailed as e:  # a full disk: nothing of it is left
                progress.stop()
                raise RunError(f"{e}; {self.intact(self.mgr.latest_step())}") from None

        loop = runner.Loop(cfg, self.run_chunk, self.evaluate, self.eval_key, sinks=[log], save=save,
                           checkpoint_every=opts.checkpoint_every, t0=time.perf_counter() - self.wall_offset,
                           progress=progress, on_first_chunk=self.first_chunk_done, at_once=self.stopped_at_once)
        with progress:
            state, end = loop.run(state, start_chunk, self.stops, saved=last_good)
        if end.kind == "nonfinite":
            where = (f"last good checkpoint: env step {end.saved:,}" if end.saved is not None
                     else "no checkpoint was saved yet")
            print(f"error: non-finite loss or parameters at env step {end.steps:,}; stopped ({where})", file=sys.stderr)
            return state, EXIT_NONFINITE
        if end.kind == "stopped":
            print(f"{signal.Signals(end.signum).name}: stopped at env step {end.steps:,}; checkpoint saved. "
                  f"Continue with: python -m pddpg_jax.run resume={self.dir}")
            return state, stopping.exit_code(end.signum)
        return state, 0

    def intact(self, last_good: int | None) -> str:
        """What a failed write leaves to continue from."""
        if last_good is None:
            return f"no checkpoint was saved before; the logs are intact and resume={self.dir} starts the run over"
        return f"checkpoint {last_good:,} and the logs are intact: resume={self.dir} continues from it"

    def plot(self):
        """learning_curve.png from the logged rows (a plot must never cost the run)."""
        from pddpg_jax import plotting

        cfg = self.cfg
        if self.opts.plot:
            with contextlib.suppress(Exception):
                plotting.learning_curve(self.dir, f"{cfg.env.name} {'PDDPG' if cfg.replay.prioritized else 'DDPG'} "
                                              f"noise={cfg.noise.kind}")

    def finish(self, state):
        final = [r for r in rundir.rows(self.dir) if r.get("eval_return") is not None]
        summary = f", final eval return {final[-1]['eval_return']:.1f}" if final else ""
        print(f"done: {int(state.env_steps):,} env steps{summary}; results in {self.dir}")


def _nbytes(tree) -> int:
    return sum(x.size * x.dtype.itemsize for x in jax.tree.leaves(tree))


def available_memory(device) -> int | None:
    """Bytes a new allocation can take on `device`: an accelerator's free memory, or on a CPU the
    system's available memory (None where neither is known)."""
    stats = device.memory_stats() if hasattr(device, "memory_stats") else None
    if stats and "bytes_limit" in stats:
        return stats["bytes_limit"] - stats.get("bytes_in_use", 0)
    try:
        with open("/proc/meminfo") as f:
            fields = dict(line.split(":", 1) for line in f)
        return int(fields["MemAvailable"].split()[0]) * 1024
    except (OSError, KeyError, ValueError):
        return None

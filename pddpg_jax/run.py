"""The command line: `python -m pddpg_jax.run env=ant noise=adaptive [key=value ...]`.

Lifecycle: resolve and validate the config (bad input: one line, exit 2, nothing written), build
and compile the programs, create the run directory (or reopen it with `resume=<run dir>`), then
loop `run_chunk` on device and, between chunks, log metrics, evaluate, checkpoint and update the
progress display. SIGINT/SIGTERM stop after the current chunk with a checkpoint (exit 130); a
non-finite loss or parameter stops the run keeping the last good checkpoint (exit 3).
"""
from __future__ import annotations

import contextlib
import datetime
import math
import signal
import sys
import time

import yaml

from pddpg_jax import rundir
from pddpg_jax.cli_config import RunOptions, UsageError, help_text, parse
from pddpg_jax.config import Config

EXIT_USAGE, EXIT_NONFINITE, EXIT_INTERRUPTED, EXIT_IO = 2, 3, 130, 1


class RunError(Exception):
    """A failure the user can act on (unwritable directory, full disk): printed as one line."""

    def __init__(self, message: str, code: int = EXIT_IO):
        super().__init__(message)
        self.code = code


def main(argv: list[str] | None = None, trainer_hook=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if "--help" in argv or "-h" in argv:
        print(help_text())
        return 0
    print_only = "--print-config" in argv
    overrides = [a for a in argv if a != "--print-config"]
    try:
        cfg, run_opts, resume, resolved = parse(overrides)
        if resume:
            cfg, run_opts, resolved = rundir.resume_config(resume, overrides)
    except UsageError as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_USAGE
    if print_only:
        print(yaml.safe_dump(resolved, sort_keys=False), end="")
        return 0
    try:
        return Session(cfg, run_opts, resolved, resume, trainer_hook).run()
    except (RunError, rundir.RunDirError) as e:
        print(f"error: {e}", file=sys.stderr)
        return e.code


class Session:
    """One invocation: start or resume a run, loop over its chunks, finish."""

    def __init__(self, cfg: Config, opts: RunOptions, resolved: dict, resume: str | None, trainer_hook=None):
        self.cfg, self.opts, self.resolved, self.resume = cfg, opts, resolved, resume
        self.trainer_hook = trainer_hook  # tests wrap the trainer (e.g. to inject a NaN)
        now = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
        self.dir = resume or opts.dir or rundir.default_path(cfg, now)
        self.steps_per_chunk = cfg.train.num_envs * cfg.train.iterations_per_chunk
        self.stop_signal = None

    def run(self) -> int:
        self.build()
        if not self.resume:  # only now: bad input above must leave nothing behind
            rundir.create(self.dir, self.resolved)
        state, start_chunk = self.start_or_resume()
        previous = {sig: signal.signal(sig, self.on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
        try:
            state, code = self.loop(state, start_chunk)
        except OSError as e:
            raise RunError(f"writing to {self.dir!r} failed: {e.strerror or e}") from None
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)
            self.log.close()
        if code == 0:
            self.finish(state)
        return code

    def build(self):
        """The trainer and its jitted programs (sharded over the devices if there are several)."""
        import jax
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

    def start_or_resume(self):
        """(state, first chunk to run): a fresh state, or the latest checkpoint's; opens the logs."""
        import jax
        from pddpg_jax import checkpoint
        from pddpg_jax.metrics_log import MetricsLog

        cfg, opts = self.cfg, self.opts
        self.mgr = rundir.checkpoints(self.dir, opts.keep_checkpoints)
        from pddpg_jax.train import run_keys
        key, self.eval_key = run_keys(jax.random.PRNGKey(cfg.seed))
        self.wall_offset, start_chunk = 0.0, 0
        if self.resume and self.mgr.latest_step() is not None:
            abstract = jax.eval_shape(self.trainer.init, key)
            state, step, has_buffer = checkpoint.restore(self.mgr, abstract)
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
            buffer_mb = checkpoint.buffer_bytes(state) / 2**20
            print(f"run directory: {self.dir}\nreplay buffer: {buffer_mb:,.1f} MiB "
                  f"({'saved' if opts.save_buffer else 'not saved'} in checkpoints); "
                  f"{cfg.num_chunks} chunks of {self.steps_per_chunk:,} env steps on {jax.devices()[0].platform}")
        return state, start_chunk

    def on_signal(self, signum, frame):
        if self.stop_signal is not None:  # a second Ctrl-C: stop now
            raise KeyboardInterrupt
        self.stop_signal = signal.Signals(signum).name

    def loop(self, state, start_chunk: int):
        """Runs chunks until the end, a stop signal (130) or a non-finite loss (3): (state, code)."""
        import jax
        from pddpg_jax import checkpoint
        from pddpg_jax.progress import Progress

        cfg, opts = self.cfg, self.opts
        last_saved = start_chunk * self.steps_per_chunk
        last_good = self.mgr.latest_step()
        progress = Progress(cfg.num_chunks * self.steps_per_chunk, last_saved, quiet=opts.quiet)
        t0 = time.perf_counter() - self.wall_offset
        with progress:
            for chunk in range(start_chunk, cfg.num_chunks):
                tc = time.perf_counter()
                state, metrics = self.run_chunk(state)
                metrics = jax.device_get(metrics)
                steps = int(metrics["env_steps"])
                if not (bool(metrics["finite"]) and math.isfinite(metrics["critic_loss"])
                        and math.isfinite(metrics["actor_loss"])):
                    progress.stop()
                    where = (f"last good checkpoint: env step {last_good:,}" if last_good is not None
                             else "no checkpoint was saved yet")
                    print(f"error: non-finite loss or parameters at env step {steps:,}; stopped ({where})",
                          file=sys.stderr)
                    return state, EXIT_NONFINITE
                # Training throughput of this chunk alone: evaluation and checkpoints are not in it
                # (the wall time and the ETA include them).
                metrics["env_steps_per_s"] = self.steps_per_chunk / (time.perf_counter() - tc)
                if cfg.evaluation_due(chunk):
                    metrics.update(jax.device_get(self.evaluate(state, jax.random.fold_in(self.eval_key, chunk))))
                metrics["wall_time"] = time.perf_counter() - t0
                progress.update(steps, self.log.write(metrics))
                last_chunk = chunk == cfg.num_chunks - 1
                if last_chunk or self.stop_signal or (opts.checkpoint_every and steps - last_saved >= opts.checkpoint_every):
                    checkpoint.save(self.mgr, steps, state, opts.save_buffer)
                    last_saved = last_good = steps
                if self.stop_signal and not last_chunk:
                    progress.stop()
                    print(f"{self.stop_signal}: stopped at env step {steps:,}; checkpoint saved. "
                          f"Continue with: python -m pddpg_jax.run resume={self.dir}")
                    return state, EXIT_INTERRUPTED
        return state, 0

    def finish(self, state):
        from pddpg_jax import plot

        cfg = self.cfg
        if self.opts.plot:
            with contextlib.suppress(Exception):
                plot.learning_curve(self.dir, f"{cfg.env.name} {'PDDPG' if cfg.replay.prioritized else 'DDPG'} "
                                              f"noise={cfg.noise.kind}")
        final = [r for r in rundir.rows(self.dir) if r.get("eval_return") is not None]
        summary = f", final eval return {final[-1]['eval_return']:.1f}" if final else ""
        print(f"done: {int(state.env_steps):,} env steps{summary}; results in {self.dir}")


if __name__ == "__main__":
    sys.exit(main())

"""The command line: `python -m pddpg_jax.run env=ant noise=adaptive [key=value ...]`.

Lifecycle: resolve and validate the config (bad input: one line, exit 2, nothing written), create
the run directory, then loop `run_chunk` on device and, between chunks, log metrics, evaluate,
checkpoint and update the progress bar. SIGINT/SIGTERM stop after the current chunk with a
checkpoint (exit 130); a non-finite loss or parameter stops the run keeping the last good
checkpoint (exit 3); `resume=<run dir>` continues a run exactly where its last checkpoint left it.
"""
from __future__ import annotations

import contextlib
import datetime
import math
import os
import signal
import sys
import time

import yaml

from pddpg_jax.cli_config import RunOptions, UsageError, default_run_dir, help_text, parse, saved_config, split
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
            cfg, run_opts, resolved = resumed_config(resume, overrides)
    except UsageError as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_USAGE
    if print_only:
        print(yaml.safe_dump(resolved, sort_keys=False), end="")
        return 0
    try:
        return Run(cfg, run_opts, resolved, resume, trainer_hook).execute()
    except RunError as e:
        print(f"error: {e}", file=sys.stderr)
        return e.code


def resumed_config(run_dir: str, overrides: list[str]) -> tuple[Config, RunOptions, dict]:
    """The saved config of a run; overrides may only touch `run.*` (how to run, not what)."""
    try:
        saved = saved_config(run_dir)
    except FileNotFoundError as e:
        raise UsageError(f"resume={e}") from None
    saved_cfg = split(saved)[0]
    changes = [o for o in overrides if not o.startswith(("resume=", "run."))]
    conflicts = _changed_keys(saved_cfg, split(_apply(saved, changes))[0]) + [
        o.split("=")[0] for o in changes if o.split("=")[0] in GROUP_FIELDS
        and o.split("=", 1)[1] != GROUP_FIELDS[o.split("=")[0]](saved_cfg)]
    if conflicts:
        raise UsageError(f"cannot resume {run_dir!r} with a different config ({', '.join(sorted(set(conflicts)))}); "
                         "only run.* options may change on resume")
    runs = _apply(saved, [o for o in overrides if o.startswith("run.")])
    runs = {**runs, "run": {**runs.get("run", {}), "dir": run_dir}, "resume": run_dir}
    return saved_cfg, split(runs)[1], runs


# What a config group selects, read back from a config (for resume's conflict check).
GROUP_FIELDS = {"env": lambda c: c.env.name, "noise": lambda c: c.noise.kind,
                "algo": lambda c: "pddpg" if c.replay.prioritized else "ddpg"}


def _apply(resolved: dict, overrides: list[str]) -> dict:
    """`section.field=value` overrides on a resolved config dict (groups are left to the caller)."""
    out = {k: (dict(v) if isinstance(v, dict) else v) for k, v in resolved.items()}
    for o in overrides:
        key, value = o.split("=", 1)
        if key in GROUP_FIELDS:
            continue
        *sections, field = key.split(".")
        node = out
        for section in sections:
            node = node.setdefault(section, {})
        node[field] = yaml.safe_load(value)
    return out


def _changed_keys(a: Config, b: Config) -> list[str]:
    flat_a, flat_b = _flat(a.to_dict()), _flat(b.to_dict())
    return [k for k in flat_a if flat_a[k] != flat_b[k]]


def _flat(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


class Run:
    def __init__(self, cfg: Config, opts: RunOptions, resolved: dict, resume: str | None, trainer_hook=None):
        self.cfg, self.opts, self.resolved, self.resume = cfg, opts, resolved, resume
        self.trainer_hook = trainer_hook  # tests wrap the trainer (e.g. to inject a NaN)
        now = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
        self.dir = resume or opts.dir or default_run_dir(cfg, now)
        self.stop_signal = None

    def prepare_dir(self):
        if not self.resume and os.path.isdir(self.dir) and os.listdir(self.dir):
            raise RunError(f"run directory {self.dir!r} exists and is not empty; "
                           f"resume it with resume={self.dir} or choose run.dir=...", EXIT_USAGE)
        try:
            os.makedirs(self.dir, exist_ok=True)
            probe = os.path.join(self.dir, ".write_test")
            with open(probe, "w") as f:
                f.write("ok")
            os.remove(probe)
            if not self.resume:
                with open(os.path.join(self.dir, "config.yaml"), "w") as f:
                    yaml.safe_dump({**self.resolved, "resume": None, "run": {**self.resolved.get("run", {}), "dir": self.dir}},
                                   f, sort_keys=False)
        except OSError as e:
            raise RunError(f"cannot write run directory {self.dir!r}: {e.strerror or e}") from None

    def on_signal(self, signum, frame):
        if self.stop_signal is not None:  # a second Ctrl-C: stop now
            raise KeyboardInterrupt
        self.stop_signal = signal.Signals(signum).name

    def execute(self) -> int:
        import jax
        from pddpg_jax import checkpoint, plot
        from pddpg_jax.logging import MetricsLog
        from pddpg_jax.progress import Progress
        import pddpg_jax as pj

        cfg, opts = self.cfg, self.opts
        trainer = pj.make_trainer(cfg)
        if self.trainer_hook is not None:
            trainer = self.trainer_hook(trainer)
        run_chunk = jax.jit(trainer.run_chunk, donate_argnums=0)
        init, place = jax.jit(trainer.init), lambda state: state
        num_devices = cfg.train.devices or jax.local_device_count()
        if num_devices > 1:  # one agent, its envs split over the devices
            from pddpg_jax.sharding import make_mesh, shard_envs
            try:
                init, run_chunk, place = shard_envs(trainer, make_mesh(num_devices))
            except ValueError as e:
                raise RunError(str(e), EXIT_USAGE) from None
        self.prepare_dir()  # only now: bad input above must leave nothing behind
        evaluate = jax.jit(trainer.evaluate)
        mgr = checkpoint.manager(os.path.join(self.dir, "checkpoints"), opts.keep_checkpoints)
        key = jax.random.PRNGKey(cfg.seed)
        eval_key = jax.random.fold_in(key, 1)
        steps_per_chunk = cfg.train.num_envs * cfg.train.iterations_per_chunk
        total_steps = cfg.num_chunks * steps_per_chunk
        wall_offset, start_chunk = 0.0, 0
        if self.resume and mgr.latest_step() is not None:
            abstract = jax.eval_shape(trainer.init, key)
            state, step, has_buffer = checkpoint.restore(mgr, abstract)
            state = place(state)
            if not has_buffer:  # saved without buffer: refill from scratch (the run is no longer exact)
                state = state.replace(replay=init(key).replay)
            start_chunk = step // steps_per_chunk
            last = [r for r in _rows(self.dir) if r["env_steps"] <= step]
            wall_offset = last[-1].get("wall_time", 0.0) if last else 0.0
            log = MetricsLog(self.dir, opts.tensorboard, resume_from_step=step)
            print(f"resuming {self.dir} from env step {step:,}" + ("" if has_buffer else " (checkpoint without replay buffer: refilling it)"))
        else:
            state = init(key)
            log = MetricsLog(self.dir, opts.tensorboard)
        buffer_mb = checkpoint.buffer_bytes(state) / 2**20
        if not opts.quiet:
            print(f"run directory: {self.dir}\nreplay buffer: {buffer_mb:,.1f} MiB "
                  f"({'saved' if opts.save_buffer else 'not saved'} in checkpoints); "
                  f"{cfg.num_chunks} chunks of {steps_per_chunk:,} env steps on {jax.devices()[0].platform}")
        last_saved = start_chunk * steps_per_chunk
        last_good = mgr.latest_step()
        previous = {sig: signal.signal(sig, self.on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
        progress = Progress(total_steps, start_chunk * steps_per_chunk, quiet=opts.quiet)
        t0 = time.perf_counter() - wall_offset
        code = 0
        try:
            with progress:
                for chunk in range(start_chunk, cfg.num_chunks):
                    tc = time.perf_counter()
                    state, metrics = run_chunk(state)
                    metrics = jax.device_get(metrics)
                    steps = int(metrics["env_steps"])
                    if not (bool(metrics["finite"]) and math.isfinite(metrics["critic_loss"]) and math.isfinite(metrics["actor_loss"])):
                        progress.stop()
                        where = f"last good checkpoint: env step {last_good:,}" if last_good is not None else "no checkpoint was saved yet"
                        print(f"error: non-finite loss or parameters at env step {steps:,}; stopped ({where})", file=sys.stderr)
                        return EXIT_NONFINITE
                    # Training throughput of this chunk alone: evaluation and checkpoints are not in it
                    # (the wall time and the ETA include them).
                    metrics["env_steps_per_s"] = steps_per_chunk / (time.perf_counter() - tc)
                    due_eval = (chunk + 1) % cfg.train.eval_every_chunks == 0 or chunk == cfg.num_chunks - 1
                    if due_eval:
                        metrics.update(jax.device_get(evaluate(state, jax.random.fold_in(eval_key, chunk))))
                    metrics["wall_time"] = time.perf_counter() - t0
                    row = log.write(metrics)
                    progress.update(steps, row)
                    last_chunk = chunk == cfg.num_chunks - 1
                    if last_chunk or self.stop_signal or (opts.checkpoint_every and steps - last_saved >= opts.checkpoint_every):
                        checkpoint.save(mgr, steps, state, opts.save_buffer)
                        last_saved = last_good = steps
                    if self.stop_signal and not last_chunk:
                        progress.stop()
                        print(f"{self.stop_signal}: stopped at env step {steps:,}; checkpoint saved. "
                              f"Continue with: python -m pddpg_jax.run resume={self.dir}")
                        code = EXIT_INTERRUPTED
                        break
        except OSError as e:
            raise RunError(f"writing to {self.dir!r} failed: {e.strerror or e}") from None
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)
            log.close()
        if code == 0:
            if opts.plot:
                with contextlib.suppress(Exception):
                    plot.learning_curve(self.dir, f"{cfg.env.name} {'PDDPG' if cfg.replay.prioritized else 'DDPG'} noise={cfg.noise.kind}")
            final = [r for r in _rows(self.dir) if r.get("eval_return") is not None]
            summary = f", final eval return {final[-1]['eval_return']:.1f}" if final else ""
            print(f"done: {int(state.env_steps):,} env steps{summary}; results in {self.dir}")
        return code


def _rows(run_dir):
    from pddpg_jax.logging import read_jsonl
    return read_jsonl(os.path.join(run_dir, "metrics.jsonl"))


if __name__ == "__main__":
    sys.exit(main())

"""The paper's experiment on one task: {DDPG, PDDPG} x {none, gaussian, ou, adaptive} x seeds.

    python experiments/paper.py env=hopper --seeds 5 --out experiments/results/paper/hopper
    python experiments/paper.py env=hopper preset=mjx --seeds 3 --out runs/hopper_mjx train.total_steps=5e6

The positional key=value arguments set the base config as for `python -m pddpg_jax.run`
(`preset=paper` unless another preset is given). DDPG is `algo=ddpg` (i.i.d. uniform replay),
PDDPG `algo=pddpg` (proportional PER). A variant's noise kind and replay buffer are static, so each
of the 8 variants is one compiled program of --seeds vmapped runs; they run one after another.
Seed k of a variant is the run `python -m pddpg_jax.run <overrides> algo=.. noise=.. seed=<seed+k>`.

Written to --out: experiment.yaml (what ran), and per variant OUT/<algo>-<noise>/ with one run
directory per seed (seed<k>/: config.yaml, metrics.jsonl, metrics.csv, as the CLI writes them), the
vmapped state's checkpoints and, once finished, a file `done`; at the end the paper's figures and
summary.md (`python -m pddpg_jax.plot OUT`). Interrupted (Ctrl-C or SIGTERM: after the current
chunk, with a checkpoint; --seconds; a kill), the same command continues: finished variants are
skipped and a started one resumes from its last checkpoint. Bad arguments: one line, exit 2.
"""
from __future__ import annotations

import pddpg_jax.commands.guard  # noqa: F401  first: a bad environment (MUJOCO_GL) is one line, not a traceback

import argparse
import os
import shutil
import signal
import sys
import time

import jax
import numpy as np
import yaml

import pddpg_jax as pj
from pddpg_jax import checkpoint, rundir
from pddpg_jax.cli_config import UsageError, parse
from pddpg_jax.metrics_log import MetricsLog
from pddpg_jax.progress import Progress
from pddpg_jax.run import wait_for
from pddpg_jax.train import run_keys

VARIANTS = tuple(f"{algo}:{noise}" for algo in ("ddpg", "pddpg") for noise in ("none", "gaussian", "ou", "adaptive"))
EXIT_USAGE, EXIT_INTERRUPTED = 2, 130


def variant_configs(overrides: list[str], variants: list[str], seeds: int):
    """{variant: (Config, resolved dict)} for every variant, each validated: a UsageError names the first bad one."""
    if not any(o.startswith("preset=") for o in overrides):
        overrides = ["preset=paper", *overrides]
    for o in overrides:
        if o.split("=", 1)[0] in ("algo", "noise", "seed", "resume"):
            raise UsageError(f"{o}: the experiment sets algo, noise and seed itself (see --variants, --seeds)")
    if seeds < 1:
        raise UsageError(f"--seeds={seeds} must be >= 1")
    out = {}
    for v in variants:
        if v not in VARIANTS:
            raise UsageError(f"--variants {v!r} is not a variant; valid: {', '.join(VARIANTS)}")
        algo, noise = v.split(":")
        cfg, _, _, resolved = parse([*overrides, f"algo={algo}", f"noise={noise}"])
        out[v] = (cfg, resolved)
    return out


class Experiment:
    def __init__(self, out: str, configs: dict, seeds: int, seconds: float, checkpoint_every: int, quiet: bool):
        self.out, self.configs, self.seeds = out, configs, seeds
        self.deadline = time.perf_counter() + seconds
        self.checkpoint_every, self.quiet = checkpoint_every, quiet
        self.stop_signal = None

    def variant_dir(self, variant: str) -> str:
        return os.path.join(self.out, variant.replace(":", "-"))

    def run(self) -> int:
        previous = {sig: signal.signal(sig, self.on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
        try:
            for variant in self.configs:
                if os.path.exists(os.path.join(self.variant_dir(variant), "done")):
                    print(f"{variant}: done already", flush=True)
                    continue
                if not self.run_variant(variant):
                    print(f"stopped in {variant}; run the same command again to continue", flush=True)
                    return EXIT_INTERRUPTED
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)
        from pddpg_jax.commands import plot
        return plot.main([self.out])

    def on_signal(self, signum, frame):
        if self.stop_signal is not None:
            print(f"{signal.Signals(signum).name} again: stopped at once; the same command continues from the last "
                  "checkpoint", file=sys.stderr, flush=True)
            os._exit(EXIT_INTERRUPTED)
        self.stop_signal = signal.Signals(signum).name
        print(f"{self.stop_signal}: stopping after this chunk, with a checkpoint", flush=True)

    def run_variant(self, variant: str) -> bool:
        """Trains one variant's seeds to the end (True) or until a stop (False, with a checkpoint)."""
        cfg, resolved = self.configs[variant]
        where = self.variant_dir(variant)
        trainer = pj.make_trainer(cfg)
        keys = [run_keys(jax.random.PRNGKey(cfg.seed + k)) for k in range(self.seeds)]
        init_keys, eval_keys = jax.numpy.stack([k for k, _ in keys]), jax.numpy.stack([k for _, k in keys])
        init = jax.jit(jax.vmap(trainer.init))
        run_chunk = jax.jit(jax.vmap(trainer.run_chunk), donate_argnums=0)
        evaluate = jax.jit(jax.vmap(trainer.evaluate))
        mgr = rundir.checkpoints(where, keep=2)
        seed_dirs = [os.path.join(where, f"seed{k}") for k in range(self.seeds)]
        steps_per_chunk = cfg.train.num_envs * cfg.train.iterations_per_chunk
        if mgr.latest_step() is None:  # new, or stopped before its first checkpoint: start over
            for k, d in enumerate(seed_dirs):
                shutil.rmtree(d, ignore_errors=True)
                rundir.create(d, {**resolved, "seed": cfg.seed + k})
            state, start, logs = init(init_keys), 0, [MetricsLog(d, tensorboard=False, resume_from_step=0) for d in seed_dirs]
        else:
            state, step, _ = checkpoint.restore(mgr, jax.eval_shape(init, init_keys))
            start, logs = step // steps_per_chunk, [MetricsLog(d, tensorboard=False, resume_from_step=step) for d in seed_dirs]
            print(f"{variant}: resuming from env step {step:,}", flush=True)
        print(f"{variant}: {self.seeds} seeds of {cfg.env.name} in one program, {cfg.num_chunks} chunks of "
              f"{steps_per_chunk:,} env steps per seed", flush=True)
        progress = Progress(cfg.num_chunks * steps_per_chunk, start * steps_per_chunk, quiet=self.quiet)
        t0, finished = time.perf_counter(), True
        try:
            with progress:
                for chunk in range(start, cfg.num_chunks):
                    tc = time.perf_counter()
                    state, metrics = run_chunk(state)
                    metrics = jax.device_get(wait_for(metrics))
                    metrics["env_steps_per_s"] = np.full(self.seeds, steps_per_chunk / (time.perf_counter() - tc))
                    if cfg.evaluation_due(chunk):
                        chunk_keys = jax.vmap(jax.random.fold_in, in_axes=(0, None))(eval_keys, chunk)
                        metrics.update(jax.device_get(evaluate(state, chunk_keys)))
                    metrics["wall_time"] = np.full(self.seeds, time.perf_counter() - t0)
                    if not metrics["finite"].all():
                        raise RuntimeError(f"{variant}: non-finite loss or parameters at chunk {chunk}")
                    rows = [log.write({k: v[i] for k, v in metrics.items()}) for i, log in enumerate(logs)]
                    progress.update(int(metrics["env_steps"][0]), rows[0], trained=bool(metrics["trained"].all()))
                    last = chunk == cfg.num_chunks - 1
                    stop = self.stop_signal is not None or time.perf_counter() > self.deadline
                    if last or stop or (chunk + 1) % self.checkpoint_every == 0:
                        checkpoint.save(mgr, int(metrics["env_steps"][0]), state, "last")
                    if stop and not last:
                        finished = False
                        break
        finally:
            for log in logs:
                log.close()
        if finished:
            open(os.path.join(where, "done"), "w").close()
        return finished


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("overrides", nargs="*", help="base config, as for python -m pddpg_jax.run (env=... etc.)")
    p.add_argument("--seeds", type=int, default=5)
    p.add_argument("--variants", nargs="+", default=list(VARIANTS), help="algo:noise, default all 8")
    p.add_argument("--out", required=True, help="the experiment directory")
    p.add_argument("--seconds", type=float, default=float("inf"), help="stop (with a checkpoint) after this much time")
    p.add_argument("--checkpoint-every", type=int, default=100, help="chunks between checkpoints")
    p.add_argument("--quiet", action="store_true", help="one line per evaluation")
    args = p.parse_args(argv)
    try:
        configs = variant_configs(args.overrides, args.variants, args.seeds)
        if args.checkpoint_every < 1:
            raise UsageError(f"--checkpoint-every={args.checkpoint_every} must be >= 1")
        what = {"overrides": args.overrides, "variants": args.variants, "seeds": args.seeds}
        saved = os.path.join(args.out, "experiment.yaml")
        if os.path.exists(saved):
            with open(saved) as f:
                before = yaml.safe_load(f)
            if before != what:
                raise UsageError(f"{args.out!r} holds another experiment ({before}); continue it with the same "
                                 "arguments or choose another --out")
    except UsageError as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_USAGE
    os.makedirs(args.out, exist_ok=True)
    with open(saved, "w") as f:
        yaml.safe_dump(what, f, sort_keys=False)
    return Experiment(args.out, configs, args.seeds, args.seconds, args.checkpoint_every, args.quiet).run()


if __name__ == "__main__":
    sys.exit(main())

"""The paper's experiment on one task: {DDPG, PDDPG} x {none, gaussian, ou, adaptive} x seeds, one program.

    python experiments/paper.py env=hopper --seeds 10 --out experiments/results/paper/hopper
    python experiments/paper.py env=hopper preset=mjx --seeds 3 --out runs/hopper_mjx train.total_steps=5e6

The positional key=value arguments set the base config as for `python -m pddpg_jax.run`
(`preset=paper` unless another preset is given). DDPG is `algo=ddpg` (i.i.d. uniform replay),
PDDPG `algo=pddpg` (proportional PER). All the variants asked for (--variants, default all 8) and
their --seeds seeds run side by side in one compiled program (a grid: pddpg_jax.runs.Grid, each run
traced with its variant's own noise and replay), so a task costs one compilation and one pass of
iterations. Seed k of a variant is the same run as `python -m pddpg_jax.run <overrides> algo=..
noise=.. seed=<seed+k>`, to float rounding (tests/test_variants.py: over a short horizon; PER turns
rounding into another draw now and then, after which the two part).

Written to --out: experiment.yaml (what ran), per variant OUT/<algo>-<noise>/ with one run directory
per seed (seed<k>/: config.yaml, metrics.jsonl, metrics.csv, as the CLI writes them) and, once
finished, a file `done`; the grid's checkpoints in OUT/checkpoints/ (unless --no-checkpoints); at the
end the paper's figures and summary.md (`python -m pddpg_jax.plot OUT`). Interrupted (Ctrl-C or
SIGTERM: after the current chunk, with a checkpoint; --seconds; a kill), the same command continues
from the last checkpoint. Bad arguments: one line, exit 2.
"""
from __future__ import annotations

from pddpg_jax import guard  # first: a bad environment (MUJOCO_GL) is one line, not a traceback

import argparse
import concurrent.futures
import os
import shutil
import sys
import time

import jax
import yaml

import pddpg_jax as pj
from pddpg_jax import checkpoint, plotting, rundir, runner, stopping
from pddpg_jax import variants as variants_lib
from pddpg_jax.cli_config import UsageError, parse
from pddpg_jax.config import TRACED_FIELDS
from pddpg_jax.metrics_log import MetricsLog
from pddpg_jax.progress import Progress
from pddpg_jax.runner import rounding_note
from pddpg_jax.train import run_keys

VARIANTS = variants_lib.VARIANTS
STOPPED_STARTING = "stopped while starting, before the first chunk; the same command starts the grid over"
EXIT_USAGE = 2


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


def one_program(configs: dict) -> pj.Config:
    """The grid program's config (the first variant's): the variants' configs may differ only in their noise
    kind, replay kind and traced hyperparameters (a UsageError names the first static field that differs)."""
    def static(cfg: pj.Config) -> dict:
        flat = {f"{section}.{name}": value for section, fields in cfg.to_dict().items() if isinstance(fields, dict)
                for name, value in fields.items()}
        for path in (*TRACED_FIELDS.values(), "noise.kind", "replay.prioritized"):
            flat.pop(path, None)
        return flat
    (first, (base, _)), *others = configs.items()
    for variant, (cfg, _) in others:
        differ = [k for k, v in static(cfg).items() if static(base)[k] != v]
        if differ:
            raise UsageError(f"{variant} and {first} differ in {differ[0]}, which one program cannot vary; set it "
                             "for every variant")
    return base


def grid_trainer(configs: dict, seeds: range) -> pj.Trainer:
    """The one program of every run, in program_inputs' order (variant-major)."""
    return pj.make_trainer(one_program(configs), variants=variants_lib.runs_of(list(configs), len(seeds)))


def program_inputs(configs: dict, seeds: range):
    """(hyperparameters, init keys, evaluation keys) of every run, stacked in the program's order
    (variant-major). Seed k of every variant gets the key of `seed=<seed + k>`, as its own CLI run
    would: seed k starts alike in all the variants (the same initial networks and first env states:
    tests/test_variants.py), which differ only in their noise kind and replay."""
    first = next(iter(configs.values()))[0]
    hp = variants_lib.stack([pj.hyperparams(c) for c, _ in configs.values() for _ in seeds])
    keys = [run_keys(jax.random.PRNGKey(first.seed + k)) for _ in configs for k in seeds]
    return hp, jax.numpy.stack([k for k, _ in keys]), jax.numpy.stack([k for _, k in keys])


def compile_as_lowered(lowerings: list) -> list:
    """Each program lowered in turn (`lowerings`: functions returning a jax Lowered) and compiled in a thread
    as soon as it is: tracing holds the GIL, XLA's compiles do not, so they overlap the next one's tracing."""
    with concurrent.futures.ThreadPoolExecutor(len(lowerings)) as pool:
        return [f.result() for f in [pool.submit(lower().compile) for lower in lowerings]]


def compiled_programs(trainer: pj.Trainer, init_keys, hp, eval_keys):
    """(init, run_chunk, evaluate) compiled ahead, the chunk (the longest compile) traced first: hopper's grid
    traces for ~20 s on a CPU core (the chunk 10, the evaluation 8), and on an H100 compiling the three one by
    one as each was first called took about as long again as their longest."""
    shapes = jax.eval_shape(trainer.init, init_keys, hp)
    run_chunk, evaluate, init = compile_as_lowered([
        lambda: jax.jit(trainer.run_chunk, donate_argnums=0).lower(shapes),
        lambda: jax.jit(trainer.evaluate).lower(shapes, eval_keys),
        lambda: jax.jit(trainer.init).lower(init_keys, hp)])
    return init, run_chunk, evaluate


class Experiment:
    def __init__(self, out: str, configs: dict, seeds: range, seconds: float, checkpoint_every: int | None,
                 quiet: bool):
        self.out, self.configs, self.seeds = out, configs, seeds
        self.started = time.perf_counter()
        self.deadline = self.started + seconds
        self.checkpoint_every, self.quiet = checkpoint_every, quiet

    def variant_dir(self, variant: str) -> str:
        return os.path.join(self.out, variant.replace(":", "-"))

    def run(self) -> int:
        with stopping.Stops(lambda signum, frame: stopping.stop_at_once(signum, STOPPED_STARTING)) as stops:
            if os.path.exists(os.path.join(self.out, "done")):
                print("the grid is done already", flush=True)
            else:
                end = self.run_grid(stops)
                if end.kind == "nonfinite":
                    bad = [f"{v} seed{k}" for i, (v, k, _, _) in enumerate(self.runs()) if i in end.bad]
                    print(f"error: non-finite loss or parameters at env step {end.steps:,}: {', '.join(bad)}",
                          file=sys.stderr)
                    return 3
                if end.kind != "done":
                    print("stopped; run the same command again to continue", flush=True)
                    return stopping.exit_code(end.signum or 2)  # a deadline too: 130, as a Ctrl-C
        try:
            print(plotting.figures_and_summary([self.out]))
        except plotting.PlotError as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
        return 0

    def runs(self):
        """(variant, seed index, run directory, its resolved config) of every run, in the program's order."""
        return [(v, k, os.path.join(self.variant_dir(v), f"seed{k}"), resolved)
                for v, (_, resolved) in self.configs.items() for k in self.seeds]

    def run_grid(self, stops: stopping.Stops) -> runner.Outcome:
        """Trains every run to the end or until a stop (with a checkpoint unless disabled)."""
        cfg = one_program(self.configs)
        names = list(self.configs)
        trainer = grid_trainer(self.configs, self.seeds)
        hp, init_keys, eval_keys = program_inputs(self.configs, self.seeds)
        init, run_chunk, evaluate = compiled_programs(trainer, init_keys, hp, eval_keys)
        runs = self.runs()
        mgr = rundir.checkpoints(os.path.join(self.out, "checkpoints"), keep=2) if self.checkpoint_every else None
        steps_per_chunk = cfg.train.num_envs * cfg.train.iterations_per_chunk
        if mgr is None or mgr.latest_step() is None:  # new, or stopped before its first checkpoint: start over
            for variant, k, where, resolved in runs:
                shutil.rmtree(where, ignore_errors=True)
                rundir.create(where, {**resolved, "seed": cfg.seed + k})
            state, start = init(init_keys, hp), 0
            logs = [MetricsLog(where, tensorboard=False, resume_from_step=0) for _, _, where, _ in runs]
        else:
            state, step, _ = checkpoint.restore(mgr, jax.eval_shape(trainer.init, init_keys, hp))
            start = step // steps_per_chunk
            logs = [MetricsLog(where, tensorboard=False, resume_from_step=step) for _, _, where, _ in runs]
            for _, _, where, _ in runs:
                rundir.record_session(where)
            print(f"resuming from env step {step:,}", flush=True)
        count = lambda n, what: f"{n} {what}" + "s" * (n != 1)
        print(f"{count(len(names), 'variant')} x {count(len(self.seeds), 'seed')} of {cfg.env.name} in one program "
              f"({len(runs)} runs), "
              f"{cfg.num_chunks} chunks of {steps_per_chunk:,} env steps per run; ready after "
              f"{time.perf_counter() - self.started:.0f} s (tracing, compiling, the first state)", flush=True)
        progress = Progress(cfg.num_chunks * steps_per_chunk, start * steps_per_chunk, quiet=self.quiet,
                            started=self.started)

        def log(chunk: runner.Chunk):
            rows = [log.write({k: v[i] for k, v in chunk.metrics.items()}, chunk.evaluated) for i, log in enumerate(logs)]
            progress.update(chunk.steps, rows[0], trained=bool(chunk.metrics["trained"].all()))

        save = None if mgr is None else (lambda state, steps: checkpoint.save(mgr, steps, state, "last"))
        loop = runner.Loop(cfg, run_chunk, evaluate, eval_keys, sinks=[log], save=save, deadline=self.deadline,
                           checkpoint_every=(self.checkpoint_every or 0) * steps_per_chunk, progress=progress,
                           at_once=lambda what: print(f"{what}; the same command continues from the last checkpoint",
                                                      file=sys.__stderr__, flush=True))
        try:
            with progress:
                state, end = loop.run(state, start, stops)
        finally:
            for log in logs:
                log.close()
        if end.kind == "done":
            for v in names:
                open(os.path.join(self.variant_dir(v), "done"), "w").close()
            open(os.path.join(self.out, "done"), "w").close()
        return end


def main(argv=None) -> int:
    p = guard.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("overrides", nargs="*", help="base config, as for python -m pddpg_jax.run (env=... etc.)")
    p.add_argument("--seeds", type=int, default=10)
    p.add_argument("--first-seed", type=int, default=0,
                   help="seed index of the first run (seeds K .. K+seeds-1): a task whose buffers do not fit one "
                        "card splits its seeds over calls, e.g. --seeds 5 then --seeds 5 --first-seed 5")
    p.add_argument("--variants", nargs="+", default=list(VARIANTS), help="algo:noise, default all 8")
    p.add_argument("--out", required=True, help="the experiment directory")
    p.add_argument("--seconds", type=float, default=float("inf"), help="stop (with a checkpoint) after this much time")
    p.add_argument("--checkpoint-every", type=int, default=100, help="chunks between checkpoints")
    p.add_argument("--no-checkpoints", action="store_true",
                   help="write none (a GPU call whose state cannot leave the machine: the replay buffers)")
    p.add_argument("--quiet", action="store_true", help="one line per evaluation")
    args = p.parse_intermixed_args(argv)  # key=value overrides before or after the options
    try:
        configs = variant_configs(args.overrides, args.variants, args.seeds)
        program = one_program(configs)
        if args.checkpoint_every < 1:
            raise UsageError(f"--checkpoint-every={args.checkpoint_every} must be >= 1")
        if args.first_seed < 0:
            raise UsageError(f"--first-seed={args.first_seed} must be >= 0")
        what = {"overrides": args.overrides, "variants": args.variants, "seeds": args.seeds}
        if args.first_seed:
            what["first_seed"] = args.first_seed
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
    note = rounding_note(program)  # as `python -m pddpg_jax.run` says it: a run ends at a whole chunk
    if note:
        print(note, flush=True)
    os.makedirs(args.out, exist_ok=True)
    with open(saved, "w") as f:
        yaml.safe_dump(what, f, sort_keys=False)
    every = None if args.no_checkpoints else args.checkpoint_every
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    return Experiment(args.out, configs, seeds, args.seconds, every, args.quiet).run()


if __name__ == "__main__":
    sys.exit(main())

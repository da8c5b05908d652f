"""Seeds x variants of the traced hyperparameters, all in one compiled, vmapped program.

    python experiments/sweep.py env=ant noise=adaptive --grid agent.critic_lr=1e-3,3e-4 agent.tau=0.005,0.001 \
        --seeds 2 --seconds 480 --out sweep_ant

The positional `key=value` arguments set the base config exactly as `python -m pddpg_jax.run` does
(config groups included). `--grid` gives comma-separated values for traced hyperparameters
(`pddpg_jax.config.TRACED_FIELDS`: learning rates, tau, gamma, reward scale, alpha, beta0, sigma,
delta, OU parameters); every combination runs with `--seeds` seeds. Sizes such as num_envs or U are
static and cannot vary inside one program. The run stops after `train.total_steps` or `--seconds`,
whichever comes first. `--also-eval key=value ...` evaluates the final policies a second time in the env
those overrides make (e.g. `env.solver_iterations=0 env.ls_iterations=0`: trained on cheaper physics,
scored on the env's own). Written to --out after every evaluation, so a run stopped from outside
keeps what it did: `sweep.md` (per variant, mean and sd over seeds: the untrained policies' eval return,
evaluated first at 0 s, then the eval return at the `--marks` wall-clock seconds, the final and the
best, and how many seeds' final return beats every untrained one), `sweep.csv` (every evaluation of
every run, beside that chunk's train return, Q, critic loss and noise sigma) and `sweep.png` (curves).
Wall-clock counts from before the trainer is built, so it includes every compilation.
"""
from __future__ import annotations

from pddpg_jax import guard  # first: a bad environment (MUJOCO_GL) is one line, not a traceback

import argparse
import csv
import itertools
import os
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

import pddpg_jax as pj
import report
from pddpg_jax import runner, stopping
from pddpg_jax.cli_config import UsageError, parse
from pddpg_jax.config import TRACED_FIELDS, ConfigError
from pddpg_jax.runner import rounding_note


# Training metrics of the last chunk, kept beside each evaluation to explain a curve.
DIAGNOSTICS = ("train_return", "q", "critic_loss", "param_noise_sigma")  # those the run has (sigma: adaptive only)


def parse_grid(items: list[str]) -> dict[str, list[float]]:
    """{'agent.tau': [0.005, 0.001], ...}; only traced hyperparameters may vary."""
    grid = {}
    for item in items:
        key, sep, values = item.partition("=")
        if not sep or key not in TRACED_FIELDS.values():
            raise UsageError(f"--grid {item!r}: the key must be one of {', '.join(TRACED_FIELDS.values())}")
        try:
            grid[key] = [float(v) for v in values.split(",")]
        except ValueError:
            raise UsageError(f"--grid {item!r}: values must be comma-separated numbers") from None
    return grid


def variants(cfg: pj.Config, grid: dict[str, list[float]]) -> list[tuple[str, pj.Hyperparams]]:
    """(label, hyperparameters) of every grid combination; each one validated as a Config."""
    out = []
    for combo in itertools.product(*grid.values()) if grid else [()]:
        changes = {}
        for key, value in zip(grid, combo):
            section, field = key.split(".")
            changes.setdefault(section, {})[field] = value
        try:
            variant = cfg.replace(**changes)
        except ConfigError as e:
            raise UsageError(str(e)) from None
        out.append((" ".join(f"{k}={v:g}" for k, v in zip(grid, combo)) or "base", pj.hyperparams(variant)))
    return out


def main(argv=None) -> int:
    p = guard.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("overrides", nargs="*", help="base config, as for python -m pddpg_jax.run")
    p.add_argument("--grid", nargs="*", default=[], help="section.field=v1,v2,... of a traced hyperparameter")
    p.add_argument("--seeds", type=int, default=1)
    p.add_argument("--seconds", type=float, default=float("inf"), help="stop after this much wall time")
    p.add_argument("--marks", type=float, nargs="*", default=[60, 180, 300],
                   help="wall-clock seconds at which sweep.md reports the eval return")
    p.add_argument("--also-eval", nargs="*", default=[], metavar="KEY=VALUE",
                   help="overrides of a second env the final policies are also evaluated in")
    p.add_argument("--out", default="sweep", help="output directory")
    args = p.parse_intermixed_args(argv)  # key=value overrides before or after the options
    try:
        cfg, _, _, _ = parse(args.overrides)
        also = parse([*args.overrides, *args.also_eval])[0] if args.also_eval else None
        runs = variants(cfg, parse_grid(args.grid))
        if args.seeds < 1:
            raise UsageError(f"--seeds={args.seeds} must be >= 1")
    except UsageError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    note = rounding_note(cfg)  # as `python -m pddpg_jax.run` says it: a run ends at a whole chunk
    if note:
        print(note, flush=True)
    os.makedirs(args.out, exist_ok=True)

    labels = [label for label, _ in runs for _ in range(args.seeds)]
    hps = jax.tree.map(lambda *x: jnp.stack(x), *[hp for _, hp in runs for _ in range(args.seeds)])
    keys = jax.random.split(jax.random.PRNGKey(cfg.seed), len(labels))
    eval_keys = jax.random.split(jax.random.PRNGKey(cfg.num_chunks), len(labels))
    t0 = time.perf_counter()  # every mark includes every compilation, init's too
    trainer = pj.make_trainer(cfg)
    programs = runner.jit_programs(trainer, over_runs=True)
    state = programs.init(keys, hps)
    print(f"{len(runs)} variants x {args.seeds} seeds = {len(labels)} runs of {cfg.env.name}, "
          f"{cfg.train.num_envs} envs each, in one program", flush=True)

    rows = []

    def record(returns, metrics, steps, wall):
        diagnostics = {k: np.asarray(metrics[k]) for k in DIAGNOSTICS if k in metrics}  # none before training
        rows.extend({"variant": label, "seed": i % args.seeds, "env_steps": steps, "wall_time": round(wall, 1),
                     "eval_return": float(r), **{k: float(v[i]) for k, v in diagnostics.items()}}
                    for i, (label, r) in enumerate(zip(labels, returns)))
        means = {label: np.mean([r["eval_return"] for r in rows[-len(labels):] if r["variant"] == label])
                 for label, _ in runs}
        print(f"{steps:,} env steps per run, {wall:.0f} s: " + "; ".join(f"{k} {v:.0f}" for k, v in means.items()),
              flush=True)
        write_outputs(args.out, rows, [label for label, _ in runs], args.marks)

    last_evaluated = [0]  # the chunk whose episode starts the second env's evaluation repeats

    def evaluated(chunk: runner.Chunk):
        if chunk.evaluated:
            last_evaluated[0] = chunk.index
            m = chunk.metrics
            record(np.asarray(m["eval_return"]), m, chunk.steps, float(np.asarray(m["wall_time"]).flat[0]))

    # The untrained policies first, at 0 s and 0 steps: the return a run has to beat to have learned. Its
    # time (evaluate's compilation, one evaluation) stays on the clock, so later marks are not flattered.
    record(np.asarray(programs.evaluate(state, eval_keys)["eval_return"]), {}, 0, 0.0)
    loop = runner.Loop(cfg, programs.run_chunk, programs.evaluate, eval_keys, sinks=[evaluated], t0=t0,
                       deadline=t0 + args.seconds, evaluate_at_deadline=True)
    with stopping.Stops() as stops:
        state, end = loop.run(state, stops=stops)
    if end.kind == "nonfinite":
        print(f"error: non-finite loss or parameters at env step {end.steps:,} in run(s) "
              f"{', '.join(labels[i] + f' seed {i % args.seeds}' for i in end.bad)}", file=sys.stderr)
        return 3
    if also is not None:  # the same policies and episode starts, scored in the second env
        other = jax.jit(jax.vmap(pj.make_trainer(also).evaluate))
        returns = np.asarray(other(state, loop.fold(eval_keys, last_evaluated[0]))["eval_return"])
        for row, r in zip(rows[-len(labels):], returns):
            row["also_eval_return"] = float(r)
        also_label = " ".join(args.also_eval)
        print(f"final policies in the env of {also_label}: " + "; ".join(
            f"{label} {np.mean(returns[[i for i, l in enumerate(labels) if l == label]]):.0f}" for label, _ in runs))
        write_outputs(args.out, rows, [label for label, _ in runs], args.marks, also_label)
    print(open(os.path.join(args.out, "sweep.md")).read())
    return stopping.exit_code(end.signum) if end.kind == "stopped" else 0


def mean_sd(values) -> str:
    """'mean +- sd (n)' of the seeds' values; the sd is over seeds (ddof=1), left out for one seed."""
    values = np.asarray(values, float)
    return f"{values.mean():.1f}" + (f" +- {values.std(ddof=1):.1f}" if len(values) > 1 else "") + f" ({len(values)})"


def summary_lines(rows: list[dict], labels: list[str], marks: list[float], also_label: str = "") -> list[str]:
    """Per variant: the untrained policies' eval return (the rows at 0 env steps; '-' without them), the eval
    return at each wall-clock mark (the last evaluation at or before it; '-' before the first), the final
    one (and the second env's), the best evaluation's mean over seeds, and how many seeds' final return
    beats every seed's untrained one."""
    also = also_label and "also_eval_return" in rows[-1]
    head = (["untrained"] + [f"eval at {m:g} s" for m in marks] + ["final eval"]
            + ([f"final, {also_label}"] if also else [])
            + ["best eval (mean)", "seeds above untrained", "env steps per run", "seconds"])
    lines = ["| variant | " + " | ".join(head) + " |", "|---" * (len(head) + 1) + "|"]
    for label in labels:
        mine = [r for r in rows if r["variant"] == label]
        times = sorted({r["wall_time"] for r in mine})
        at = lambda t: [r["eval_return"] for r in mine if r["wall_time"] == t]  # noqa: E731
        # '-' for a mark before the first evaluation or after the last (the final column has that one)
        untrained = [r["eval_return"] for r in mine if r["env_steps"] == 0]
        cells = [mean_sd(untrained) if untrained else "-"]
        cells += [mean_sd(at(max(w for w in times if w <= m))) if times[0] <= m <= times[-1] else "-" for m in marks]
        cells.append(mean_sd(at(times[-1])))
        if also:
            cells.append(mean_sd([r["also_eval_return"] for r in mine if r["wall_time"] == times[-1]]))
        best = max(np.mean(at(t)) for t in times)
        final = at(times[-1])
        # a seed has learned when its final return beats every seed's untrained one
        above = f"{sum(r > max(untrained) for r in final)}/{len(final)}" if untrained else "-"
        cells += [f"{best:.1f}", above, f"{mine[-1]['env_steps']:,}", f"{times[-1]:.0f}"]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return lines


def write_outputs(out: str, rows: list[dict], labels: list[str], marks: list[float] = (), also_label: str = ""):
    with open(os.path.join(out, "sweep.csv"), "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[-1]), restval="")
        writer.writeheader()
        writer.writerows(rows)
    steps = sorted({r["env_steps"] for r in rows})
    curve = {label: [float(np.mean([r["eval_return"] for r in rows if r["variant"] == label and r["env_steps"] == s]))
                     for s in steps] for label in labels}
    lines = [*report.header("Sweep"), *summary_lines(rows, labels, list(marks), also_label)]
    with open(os.path.join(out, "sweep.md"), "w") as f:
        f.write("\n".join(lines) + "\n")

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7, 4))
    for label in labels:
        ax.plot(steps, curve[label], marker="o", label=label)
    ax.set(xlabel="env steps per run", ylabel="eval return (mean over seeds)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(os.path.join(out, "sweep.png"), dpi=100)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())

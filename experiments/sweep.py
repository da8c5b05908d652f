"""Seeds x variants of the traced hyperparameters, all in one compiled, vmapped program.

    python experiments/sweep.py env=ant noise=adaptive --grid agent.critic_lr=1e-3,3e-4 agent.tau=0.005,0.001 \
        --seeds 2 --seconds 480 --out sweep_ant

The positional `key=value` arguments set the base config exactly as `python -m pddpg_jax.run` does
(config groups included). `--grid` gives comma-separated values for traced hyperparameters
(`pddpg_jax.config.TRACED_FIELDS`: learning rates, tau, gamma, reward scale, alpha, beta0, sigma,
delta, OU parameters); every combination runs with `--seeds` seeds. Sizes such as num_envs or U are
static and cannot vary inside one program. The run stops after `train.total_steps` or `--seconds`,
whichever comes first. Written to --out: `sweep.md` (final and best eval return per variant,
mean over seeds), `sweep.csv` (every evaluation of every run, beside
that chunk's train return, Q, critic loss and noise sigma) and `sweep.png` (curves).
"""
from __future__ import annotations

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
from pddpg_jax.cli_config import UsageError, parse
from pddpg_jax.config import TRACED_FIELDS, ConfigError


# Training metrics of the last chunk, kept beside each evaluation to explain a curve.
DIAGNOSTICS = ("train_return", "q", "critic_loss", "param_noise_sigma")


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
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("overrides", nargs="*", help="base config, as for python -m pddpg_jax.run")
    p.add_argument("--grid", nargs="*", default=[], help="section.field=v1,v2,... of a traced hyperparameter")
    p.add_argument("--seeds", type=int, default=1)
    p.add_argument("--seconds", type=float, default=float("inf"), help="stop after this much wall time")
    p.add_argument("--out", default="sweep", help="output directory")
    args = p.parse_args(argv)
    try:
        cfg, _, _, _ = parse(args.overrides)
        runs = variants(cfg, parse_grid(args.grid))
        if args.seeds < 1:
            raise UsageError(f"--seeds={args.seeds} must be >= 1")
    except UsageError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    os.makedirs(args.out, exist_ok=True)

    labels = [label for label, _ in runs for _ in range(args.seeds)]
    hps = jax.tree.map(lambda *x: jnp.stack(x), *[hp for _, hp in runs for _ in range(args.seeds)])
    keys = jax.random.split(jax.random.PRNGKey(cfg.seed), len(labels))
    trainer = pj.make_trainer(cfg)
    state = jax.jit(jax.vmap(trainer.init))(keys, hps)
    run_chunk = jax.jit(jax.vmap(trainer.run_chunk), donate_argnums=0)
    evaluate = jax.jit(jax.vmap(trainer.evaluate))
    print(f"{len(runs)} variants x {args.seeds} seeds = {len(labels)} runs of {cfg.env.name}, "
          f"{cfg.train.num_envs} envs each, in one program", flush=True)

    rows, t0 = [], time.perf_counter()
    for chunk in range(cfg.num_chunks):
        state, metrics = run_chunk(state)
        last = chunk == cfg.num_chunks - 1 or time.perf_counter() - t0 > args.seconds
        if cfg.evaluation_due(chunk) or last:
            returns = np.asarray(evaluate(state, jax.random.split(jax.random.PRNGKey(chunk), len(labels)))["eval_return"])
            steps, wall = int(np.asarray(metrics["env_steps"])[0]), time.perf_counter() - t0
            diagnostics = {k: np.asarray(metrics[k]) for k in DIAGNOSTICS}
            rows += [{"variant": label, "seed": i % args.seeds, "env_steps": steps, "wall_time": round(wall, 1),
                      "eval_return": float(r), **{k: float(v[i]) for k, v in diagnostics.items()}}
                     for i, (label, r) in enumerate(zip(labels, returns))]
            means = {label: np.mean([r["eval_return"] for r in rows[-len(labels):] if r["variant"] == label])
                     for label, _ in runs}
            print(f"{steps:,} env steps per run, {wall:.0f} s: " + "; ".join(f"{k} {v:.0f}" for k, v in means.items()),
                  flush=True)
        if last:
            break
    write_outputs(args.out, rows, [label for label, _ in runs])
    return 0


def write_outputs(out: str, rows: list[dict], labels: list[str]):
    with open(os.path.join(out, "sweep.csv"), "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    steps = sorted({r["env_steps"] for r in rows})
    curve = {label: [float(np.mean([r["eval_return"] for r in rows if r["variant"] == label and r["env_steps"] == s]))
                     for s in steps] for label in labels}
    lines = [*report.header("Sweep"),
             "| variant | final eval (mean over seeds) | best eval | env steps per run |", "|---|---|---|---|"]
    lines += [f"| {label} | {curve[label][-1]:.1f} | {max(curve[label]):.1f} | {steps[-1]:,} |" for label in labels]
    with open(os.path.join(out, "sweep.md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    print("\n".join(lines))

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

"""Learning curves: one run's PNG, and for any set of runs the paper's figures and a table.

    python -m pddpg_jax.plot RUN_DIR_OR_EXPERIMENT_DIR [...] [--out DIR]

Every run directory below the paths given (one holding config.yaml and metrics.jsonl, as
`python -m pddpg_jax.run` and experiments/paper.py write them) is read and grouped by env, algorithm
(PDDPG or DDPG) and noise; seeds of a group are its runs. Per env, in DIR (default: the first path):
  fig1_<env>.png  PDDPG vs DDPG without noise        (the paper's Fig. 1)
  fig2_<env>.png  PDDPG under each noise             (Fig. 2)
  fig3_<env>.png  the best PDDPG+noise vs DDPG with that noise and without   (Fig. 3)
each with overall reward, reward history and eval return against the paper's epoch, the mean over
seeds and a 95% bootstrap band; a figure is skipped when its groups are missing. summary.md holds
per group the final reward history and eval return as mean and IQM with 95% stratified-bootstrap
intervals, and per noise the probability that PDDPG improves on DDPG (pddpg_jax.stats).
"""
from __future__ import annotations

import os
from typing import NamedTuple

import numpy as np

from pddpg_jax.metrics_log import read_jsonl

CURVES = (("overall_reward", "overall reward (mean of all episodes)"),
          ("reward_history", "reward history (last 100 episodes)"), ("eval_return", "eval return (deterministic)"))
NOISES = ("none", "gaussian", "ou", "adaptive")


def learning_curve(run_dir: str, title: str = "") -> str:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = read_jsonl(os.path.join(run_dir, "metrics.jsonl"))
    fig, (ax_steps, ax_time) = plt.subplots(1, 2, figsize=(11, 4))
    for key, label in (("eval_return", "eval return (deterministic actor)"), ("train_return", "train episode return"),
                       ("overall_reward", "overall reward (mean of all training episodes)"),
                       ("reward_history", "reward history (mean of the last 100)")):
        pts = [(r["env_steps"], r.get("wall_time"), r[key]) for r in rows if r.get(key) is not None]
        if pts:
            ax_steps.plot([p[0] for p in pts], [p[2] for p in pts], label=label, marker="o" if key == "eval_return" else None)
            if key == "eval_return" and all(p[1] is not None for p in pts):
                ax_time.plot([p[1] / 60 for p in pts], [p[2] for p in pts], marker="o")
    ax_steps.set(xlabel="env steps", ylabel="return", title=title)
    ax_time.set(xlabel="wall-clock minutes", ylabel="eval return", title="eval return over time")
    ax_steps.legend(fontsize=7)
    fig.tight_layout()
    path = os.path.join(run_dir, "learning_curve.png")
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


class Run(NamedTuple):
    env: str
    algo: str     # PDDPG | DDPG
    noise: str
    rows: list


def find_runs(paths: list[str]) -> list[Run]:
    """Every run directory at or below `paths`, with its group and metric rows."""
    from pddpg_jax.cli_config import split
    from pddpg_jax.rundir import saved_config

    runs = []
    for path in paths:
        for here, _, files in sorted(os.walk(path)):
            if "config.yaml" in files and "metrics.jsonl" in files:
                cfg = split(saved_config(here))[0]
                rows = read_jsonl(os.path.join(here, "metrics.jsonl"))
                if rows:
                    runs.append(Run(str(cfg.env.name), "PDDPG" if cfg.replay.prioritized else "DDPG", cfg.noise.kind,
                                    [{**r, "epoch": r.get("epoch", r["env_steps"] / cfg.train.epoch_steps)} for r in rows]))
    return runs


def groups(runs: list[Run]) -> dict[tuple, list[Run]]:
    out: dict[tuple, list[Run]] = {}
    for run in runs:
        out.setdefault((run.env, run.algo, run.noise), []).append(run)
    return out


def curve(runs: list[Run], key: str) -> tuple[np.ndarray, np.ndarray]:
    """(epochs, values (runs, epochs)) at the epochs every run logged `key` at."""
    per_run = [{r["epoch"]: r[key] for r in run.rows if r.get(key) is not None} for run in runs]
    epochs = sorted(set.intersection(*(set(p) for p in per_run))) if per_run else []
    return np.asarray(epochs), np.asarray([[p[e] for e in epochs] for p in per_run], np.float64)


def final(runs: list[Run], key: str) -> np.ndarray:
    """Each run's last logged `key` (NaN if it logged none)."""
    return np.asarray([next((r[key] for r in reversed(run.rows) if r.get(key) is not None), np.nan) for run in runs])


def label(algo: str, noise: str) -> str:
    return f"{algo}" + ("" if noise == "none" else f" + {noise}")


def figure(path: str, title: str, members: dict[str, list[Run]]) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from pddpg_jax import stats

    fig, axes = plt.subplots(1, len(CURVES), figsize=(15, 4))
    for ax, (key, name) in zip(axes, CURVES):
        for i, (name_of_group, runs) in enumerate(members.items()):
            epochs, values = curve(runs, key)
            if not len(epochs):
                continue
            mean, low, high = stats.band(values, seed=i) if len(runs) > 1 else (values[0], values[0], values[0])
            ax.plot(epochs, mean, label=f"{name_of_group} ({len(runs)} seeds)", color=f"C{i}")
            ax.fill_between(epochs, low, high, color=f"C{i}", alpha=0.2)
        ax.set(xlabel="epoch (2,000 env steps)" if key != "eval_return" else "epoch", title=name)
    axes[0].set_ylabel(title)
    if axes[0].get_legend_handles_labels()[0]:
        axes[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def best_noise(by_group: dict, env: str) -> str | None:
    """The noise under which PDDPG's final reward history (mean over seeds) is highest."""
    scores = {n: final(by_group[(env, "PDDPG", n)], "reward_history") for n in NOISES[1:] if (env, "PDDPG", n) in by_group}
    scores = {n: float(np.mean(x[np.isfinite(x)])) for n, x in scores.items() if np.isfinite(x).any()}
    return max(scores, key=scores.get) if scores else None


def figures(by_group: dict, out: str) -> list[str]:
    written = []
    for env in sorted({g[0] for g in by_group}):
        has = lambda algo, noise: (env, algo, noise) in by_group
        def members(*pairs):
            return {label(a, n): by_group[(env, a, n)] for a, n in pairs if has(a, n)}
        plans = {"fig1": [("PDDPG", "none"), ("DDPG", "none")], "fig2": [("PDDPG", n) for n in NOISES]}
        noise = best_noise(by_group, env)
        if noise:
            plans["fig3"] = [("PDDPG", noise), ("DDPG", noise), ("DDPG", "none")]
        for name, pairs in plans.items():
            chosen = members(*pairs)
            if len(chosen) >= 2:
                path = os.path.join(out, f"{name}_{env}.png")
                figure(path, f"{env}: {name}", chosen)
                written.append(path)
    return written


def summary(by_group: dict) -> list[str]:
    """Markdown: per group the final scores with intervals, per env and noise PDDPG's improvement."""
    from pddpg_jax import stats

    lines = ["| env | algorithm | noise | seeds | final reward history: mean [95% CI] | IQM [95% CI] | "
             "final eval return: mean [95% CI] | IQM [95% CI] |", "|---|---|---|---|---|---|---|---|"]
    for (env, algo, noise), runs in sorted(by_group.items()):
        cells = []
        for key in ("reward_history", "eval_return"):
            scores = final(runs, key)
            scores = scores[np.isfinite(scores)]
            cells += [str(stats.mean(scores)), str(stats.iqm(scores))] if len(scores) > 1 else \
                     [f"{scores[0]:.1f}" if len(scores) else "-", "-"]
        lines.append(f"| {env} | {algo} | {noise} | {len(runs)} | " + " | ".join(cells) + " |")
    lines += ["", "Probability that a PDDPG run's final reward history beats a DDPG run's, same env and noise "
              "(0.5: no difference), with its 95% stratified-bootstrap interval:", "",
              "| env | noise | P(PDDPG > DDPG) [95% CI] |", "|---|---|---|"]
    for env, algo, noise in sorted(by_group):
        if algo == "PDDPG" and (env, "DDPG", noise) in by_group:
            p = stats.probability_of_improvement(final(by_group[(env, "PDDPG", noise)], "reward_history"),
                                                 final(by_group[(env, "DDPG", noise)], "reward_history"))
            lines.append(f"| {env} | {noise} | {p.value:.2f} [{p.low:.2f}, {p.high:.2f}] |")
    return lines


if __name__ == "__main__":  # python -m pddpg_jax.plot: the command, pddpg_jax/commands/plot.py
    from pddpg_jax.commands.plot import main
    raise SystemExit(main())

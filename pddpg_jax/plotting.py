"""Learning curves: one run's PNG, and for any set of runs the paper's figures and a table.

    python -m pddpg_jax.plot RUN_DIR_OR_EXPERIMENT_DIR [...] [--out DIR] [--stopped]

Every run directory below the paths given (one holding config.yaml, as `python -m pddpg_jax.run` and
experiments/paper.py write them) is read and grouped by env, algorithm (PDDPG or DDPG) and noise;
seeds of a group are its runs. A run counts only once it has finished: its last logged env step has
reached its config's train.total_steps. Unfinished runs are left out of every figure and number and
listed as missing; with --stopped, a task none of whose runs finished (a grid stopped by a deadline) is
read at the last env step all its runs reached, and summary.md names that step. In DIR (default: the
first path), for each curve (reward_history: baselines' mean return of the last 100 training episodes;
overall_reward: of all so far; eval_return: the deterministic actor's), one figure with one panel per
env, as the paper's:
  fig1_<curve>.png  PDDPG vs DDPG without noise        (the paper's Fig. 1)
  fig2_<curve>.png  PDDPG under each noise             (Fig. 2)
  fig3_<curve>.png  PDDPG with its best noise vs DDPG with that noise and without   (Fig. 3)
return against the epoch (of train.epoch_steps env steps, as configured), the mean over seeds and its
95% bootstrap band. Fig. 3's best noise is chosen on the selection seeds and drawn on the test seeds
(`split_seeds`), so a lucky noise is not shown at its luckiest. summary.md holds per group the final
reward history and eval return as median (order-statistic interval) and IQM with 95% intervals, per env
and noise the probability that PDDPG improves on DDPG (pddpg_jax.stats), the missing runs, and the
finished runs left out of a score and why (no rows of it, or it went NaN: diverged). Runs that must not
be pooled (pooling_refusal: one seed twice, configs that differ beyond the seed and the variant) are
refused in one line.
"""
from __future__ import annotations

import os
import textwrap
from typing import NamedTuple

import numpy as np

from pddpg_jax.config import NOISE_KINDS
from pddpg_jax.metrics_log import read_rows

CURVES = {"reward_history": "reward history (mean return of the last 100 training episodes)",
          "overall_reward": "overall reward (mean return of all training episodes)",
          "eval_return": "eval return (deterministic actor)"}
NOISES = NOISE_KINDS  # the paper's order: none, gaussian, ou, adaptive
ACTION_NOISES = NOISES[1:]  # the noises a "best noise" is chosen from
# The paper's ten tasks, in its order: eight it names, humanoid and swimmer from the usual MuJoCo suite.
# Any other env (the toy `fast` among them) is drawn if given but never counted among them.
PAPER_TASKS = ("halfcheetah", "hopper", "walker2d", "ant", "reacher", "inverted_pendulum", "inverted_double_pendulum",
               "humanoidstandup", "humanoid", "swimmer")


def learning_curve(run_dir: str, title: str = "") -> str:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = read_rows(run_dir)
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
    seed: int
    rows: list
    path: str
    epoch_steps: int   # the config's train.epoch_steps: the x axis's unit
    total_steps: int   # the config's train.total_steps: a run has finished when it logged this many
    config: dict | None = None  # the resolved config.yaml, flattened ("train.total_steps": 2000000, ...)

    @property
    def last_step(self) -> int:
        return int(self.rows[-1]["env_steps"]) if self.rows else 0

    @property
    def finished(self) -> bool:
        return self.last_step >= self.total_steps


def find_runs(paths: list[str], unreadable: list | None = None) -> list[Run]:
    """Every run directory (holding config.yaml) at or below `paths`, finished or not. With a list
    `unreadable`, a run whose metrics.jsonl does not parse (a line torn by a kill mid-write) is put
    there as (run directory, why) instead of stopping the read."""
    import json

    from pddpg_jax.config import config_of_run
    from pddpg_jax.rundir import saved_config

    runs = []
    for path in paths:
        for here, _, files in sorted(os.walk(path)):
            if "config.yaml" in files:
                resolved = saved_config(here)
                cfg = config_of_run(resolved)
                try:
                    rows = read_rows(here)
                except json.JSONDecodeError as e:
                    if unreadable is None:
                        raise
                    unreadable.append((here, f"metrics.jsonl does not parse ({e.msg})"))
                    continue
                e = cfg.train.epoch_steps
                runs.append(Run(str(cfg.env.name), "PDDPG" if cfg.replay.prioritized else "DDPG", cfg.noise.kind,
                                int(cfg.seed), [{**r, "epoch": r.get("epoch", r["env_steps"] / e)} for r in rows],
                                here, e, cfg.train.total_steps, flat_config(resolved)))
    return runs


def flat_config(resolved: dict, prefix: str = "") -> dict:
    """A resolved config as {"section.field": value} (lists as tuples), without Hydra's group choices."""
    out = {}
    for key, value in resolved.items():
        if not prefix and key == "choices":
            continue
        if isinstance(value, dict):
            out.update(flat_config(value, f"{prefix}{key}."))
        else:
            out[prefix + key] = tuple(value) if isinstance(value, list) else value
    return out


# Fields in which a task's runs may differ: the seed, what makes a variant (its replay and noise kind), and
# how a run was operated (its directory, checkpoints, logging), which changes no number it logs.
SEED_FIELDS = ("seed",)
VARIANT_FIELDS = ("replay.prioritized", "noise.kind")
OPERATIONAL = ("resume", "run.")


def _differing(runs: list[Run], free: tuple[str, ...]) -> tuple[str, dict] | None:
    """(the first config field, {value: run paths}, fewest runs first) in which `runs` differ,
    ignoring fields starting with any of `free`; None when they agree (or carry no config)."""
    configs = [(r, r.config) for r in runs if r.config is not None]
    fields = sorted({k for _, c in configs for k in c if not k.startswith(free)})
    for field in fields:
        by: dict = {}
        for r, c in configs:
            by.setdefault(repr(c.get(field)), []).append(r)
        if len(by) > 1:  # the odd ones out (fewest runs) first
            return field, {rs[0].config.get(field): [r.path for r in rs] for rs in sorted(by.values(), key=len)}
    return None


def _value(v) -> str:
    return f"{v:,}" if isinstance(v, int) and not isinstance(v, bool) else str(v)


def pooling_refusal(runs: list[Run]) -> str | None:
    """One line naming runs that must not be pooled, or None: one (task, algo, noise, seed) found
    twice (a rerun beside the first); a task's runs whose configs differ in anything but the seed and
    the variant (replay.prioritized, noise.kind; operational run.* fields aside); a variant's seeds
    whose configs differ in anything but the seed (five seeds at replay.alpha=0 among the rest)."""
    seen: dict = {}
    for r in runs:
        seen.setdefault((r.env, r.algo, r.noise, r.seed), []).append(r.path)
    twice = [f"{' and '.join(paths)} (both {env} {algo} {noise} seed {seed})"
             for (env, algo, noise, seed), paths in seen.items() if len(paths) > 1]
    if twice:
        return "the same run twice: " + "; ".join(twice) + "; keep one of each"
    by_task: dict = {}
    for r in runs:
        by_task.setdefault(r.env, []).append(r)
    for env, task_runs in sorted(by_task.items()):
        lengths = {r.total_steps for r in task_runs}
        if len(lengths) > 1:  # also without configs (runs built in memory)
            paths = {t: [r.path for r in task_runs if r.total_steps == t] for t in sorted(lengths)}
            return f"runs of different lengths in one task: {env}: " + ", ".join(
                f"train.total_steps={t:,} ({', '.join(p)})" for t, p in paths.items())
        # a variant's own seeds first (the narrowest line), then the task's variants against each other
        for who, members, free in [
                (f"{env} {a} {n}", [r for r in task_runs if (r.algo, r.noise) == (a, n)], SEED_FIELDS + OPERATIONAL)
                for a, n in sorted({(r.algo, r.noise) for r in task_runs})] + [
                (env, task_runs, SEED_FIELDS + VARIANT_FIELDS + OPERATIONAL)]:
            found = _differing(members, free)
            if found:
                field, paths = found
                return (f"runs of {who} differ in {field}: " + ", ".join(
                    f"{field}={_value(v)} ({', '.join(p)})" for v, p in paths.items())
                        + "; pool only runs that differ in the seed (and the variant)")
    return None


class RefusedRuns(ValueError):
    """Runs that must not be pooled (pooling_refusal says which and why)."""


def refuse_pooling(runs: list[Run]) -> None:
    """Raises RefusedRuns with pooling_refusal's line when `runs` must not be pooled."""
    why = pooling_refusal(runs)
    if why:
        raise RefusedRuns(why)


def unusable(run: Run, key: str) -> str | None:
    """Why `run` gives no final `key`, or None: it logged none ("no <key> rows"), or its `key` went
    NaN or null after a finite value (a diverged run: metrics_log writes a NaN reward history as null,
    and reading its last finite value would score the run before it diverged)."""
    values = [(r["env_steps"], r.get(key)) for r in run.rows]
    seen = False
    for step, v in values:
        finite = v is not None and np.isfinite(v)
        if seen and not finite and (key != "eval_return" or v is not None):  # eval_return is null between evaluations
            return f"diverged: {key} {'NaN' if v is not None else 'null'} from env step {step:,} on"
        seen |= finite
    if not seen:
        return f"no {key} rows" if all(v is None for _, v in values) else f"diverged: {key} never finite"
    return None


def usable_and_dropped(runs: list[Run], key: str) -> tuple[list[Run], list[tuple[Run, str]]]:
    """(runs with a final `key`, [(run, why) for the others]): a report scores the first and lists the rest."""
    why = [(r, unusable(r, key)) for r in runs]
    return [r for r, w in why if w is None], [(r, w) for r, w in why if w is not None]


def dropped_lines(dropped: list[tuple[Run, str]], what: str = "") -> list[str]:
    """Markdown: the finished runs left out because they give no score, each with why."""
    if not dropped:
        return []
    return ["", f"Dropped runs{what}: {len(dropped)} finished but without a score, left out of every number:", "",
            "| env | algorithm | noise | seed | why | run directory |", "|---|---|---|---|---|---|",
            *(f"| {r.env} | {r.algo} | {r.noise} | {r.seed} | {w} | {r.path} |"
              for r, w in sorted(dropped, key=lambda d: (d[0].env, d[0].algo, d[0].noise, d[0].seed)))]


def finished_and_missing(runs: list[Run]) -> tuple[list[Run], list[Run]]:
    """(finished runs, unfinished ones): an unfinished run's last row is not its final score."""
    return [r for r in runs if r.finished], [r for r in runs if not r.finished]


class Stopped(NamedTuple):
    """A task read where its grid stopped (read_stopped): every run's rows up to `step`, its last evaluation
    at `last_eval` (0: none by then), where the runs were configured for `total_steps`."""
    step: int
    total_steps: int
    last_eval: int


def read_stopped(runs: list[Run]) -> tuple[list[Run], dict[str, Stopped]]:
    """Each task (env) none of whose runs finished (a grid stopped by its call's deadline) read at the last
    env step that all its runs reached: each run's rows cut there, that step taken as its end, so the task's
    runs are scored side by side at one horizon. Returns the runs and, for every task so read, where
    (Stopped), which every report states. A task with a finished run, or a run with no rows, is left as it
    was (its unfinished runs stay missing)."""
    by_env: dict = {}
    for r in runs:
        by_env.setdefault(r.env, []).append(r)
    stopped = {}
    for env, task_runs in by_env.items():
        if any(r.finished for r in task_runs) or not all(r.rows for r in task_runs):
            continue
        step = min(r.last_step for r in task_runs)
        evals = [max((int(row["env_steps"]) for row in r.rows if row["env_steps"] <= step
                      and row.get("eval_return") is not None), default=0) for r in task_runs]
        stopped[env] = Stopped(step, task_runs[0].total_steps, min(evals))
    cut = [r._replace(rows=[row for row in r.rows if row["env_steps"] <= stopped[r.env].step],
                      total_steps=stopped[r.env].step) if r.env in stopped else r for r in runs]
    return cut, stopped


def stopped_lines(stopped: dict[str, Stopped]) -> list[str]:
    """Markdown: the tasks read where their grids stopped, not at train.total_steps."""
    if not stopped:
        return []
    return ["Stopped grids, read at the last env step all their runs reached (every number of such a task is its "
            "runs' value there, not at train.total_steps): " + "; ".join(
                f"{env} at {s.step:,} of {s.total_steps:,} env steps ({s.step / s.total_steps:.1%}; "
                + (f"its last evaluation at {s.last_eval:,})" if s.last_eval else "no evaluation by then)")
                for env, s in sorted(stopped.items())) + ".", ""]


def missing_lines(missing: list[Run]) -> list[str]:
    """Markdown: the unfinished runs, left out of every figure and number."""
    if not missing:
        return ["Missing runs: none (every run found has finished)."]
    lines = [f"Missing runs: {len(missing)} unfinished, left out of every figure and number:", "",
             "| env | algorithm | noise | seed | env steps logged | of | run directory |", "|---|---|---|---|---|---|---|"]
    for r in sorted(missing, key=lambda r: (r.env, r.algo, r.noise, r.seed)):
        lines.append(f"| {r.env} | {r.algo} | {r.noise} | {r.seed} | {r.last_step:,} | {r.total_steps:,} | {r.path} |")
    return lines


def unreadable_lines(unreadable: list) -> list[str]:
    """Markdown: the runs find_runs could not read, (run directory, why) each."""
    if not unreadable:
        return []
    return ["", f"Unreadable runs: {len(unreadable)}, left out of every figure and number:", "",
            "| run directory | why |", "|---|---|", *(f"| {path} | {why} |" for path, why in unreadable)]


def groups(runs: list[Run]) -> dict[tuple, list[Run]]:
    out: dict[tuple, list[Run]] = {}
    for run in sorted(runs, key=lambda r: r.seed):
        out.setdefault((run.env, run.algo, run.noise), []).append(run)
    return out


def split_seeds(runs: list[Run]) -> tuple[list[Run], list[Run]]:
    """(selection runs, test runs): even seeds choose (a best noise, a peak epoch), odd seeds test
    the choice. Fixed by the seed alone, so a missing run moves no other run between the halves."""
    return [r for r in runs if r.seed % 2 == 0], [r for r in runs if r.seed % 2 == 1]


def ordered_envs(envs) -> list[str]:
    """The paper's tasks in its order, then any other env."""
    envs = set(envs)
    return [t for t in PAPER_TASKS if t in envs] + sorted(envs - set(PAPER_TASKS))


def curve(runs: list[Run], key: str, x: str = "epoch") -> tuple[np.ndarray, np.ndarray]:
    """(xs, values (runs, xs)) at the points every run logged `key` at; x: "epoch" (a figure's axis)
    or "env_steps" (comparing runs: an epoch number means other env steps under another epoch_steps)."""
    per_run = [{r[x]: r[key] for r in run.rows if r.get(key) is not None} for run in runs]
    epochs = sorted(set.intersection(*(set(p) for p in per_run))) if per_run else []
    return np.asarray(epochs), np.asarray([[p[e] for e in epochs] for p in per_run], np.float64)


def final(runs: list[Run], key: str = "reward_history") -> np.ndarray:
    """Each run's last logged `key` (NaN if it logged none)."""
    return np.asarray([next((r[key] for r in reversed(run.rows) if r.get(key) is not None), np.nan) for run in runs])


def label(algo: str, noise: str) -> str:
    return f"{algo}" + ("" if noise == "none" else f" + {noise}")


def epoch_label(runs: list[Run]) -> str:
    """The x axis: 'epoch (2,000 env steps)', from the runs' own configs."""
    sizes = sorted({r.epoch_steps for r in runs})
    return "epoch (" + " / ".join(f"{s:,}" for s in sizes) + " env steps)" + (" MIXED" if len(sizes) > 1 else "")


def best_noise(by_group: dict, env: str, algo: str = "PDDPG") -> str | None:
    """The action noise under which `algo`'s final reward history, averaged over its selection
    seeds (split_seeds), is highest; None when no noise has a selection run."""
    scores = {}
    for noise in ACTION_NOISES:
        selection, _ = split_seeds(by_group.get((env, algo, noise), []))
        x = final(selection)
        if np.isfinite(x).any():
            scores[noise] = float(np.nanmean(x))
    return max(scores, key=scores.get) if scores else None


def panel_labels(env: str, members: dict[str, list[Run]]) -> dict[str, str]:
    """A panel's title and axis labels: the env, the epoch as its runs configured it, "return"."""
    return {"title": env, "xlabel": epoch_label([r for runs in members.values() for r in runs]), "ylabel": "return"}


def curves_figure(path: str, panels: dict[str, dict[str, list[Run]]], key: str, title: str) -> None:
    """One figure, one panel per env: each group's mean curve of `key` over its runs, with its 95% band."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from pddpg_jax import stats

    cols = min(5, len(panels))
    rows = -(-len(panels) // cols)
    # the title wrapped to the figure's width (~45 characters a panel at this size): one panel cut it off
    suptitle = textwrap.fill(f"{title}; {CURVES.get(key, key)}; mean over seeds (seeds in brackets), 95% band", 45 * cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.6 * cols, 3.0 * rows + 0.3 + 0.15 * (suptitle.count("\n") + 2)),
                             squeeze=False)
    for ax, (env, members) in zip(axes.flat, panels.items()):
        for i, (name, runs) in enumerate(members.items()):  # colour by place: Fig. 3's roles keep theirs
            epochs, values = curve(runs, key)
            if not len(epochs):
                continue
            colour = f"C{i}"
            mean, low, high = stats.band(values)
            ax.plot(epochs, mean, label=f"{name} ({len(runs)})", color=colour)
            ax.fill_between(epochs, low, high, color=colour, alpha=0.2)
        ax.set(**panel_labels(env, members))
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=6)
    for ax in list(axes.flat)[len(panels):]:
        ax.set_visible(False)
    fig.suptitle(suptitle, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def paper_panels(by_group: dict) -> dict[str, dict[str, dict[str, list[Run]]]]:
    """{figure: {env: {group label: runs}}} for the paper's Fig. 1-3; an env appears in a figure
    when it has at least two of that figure's groups."""
    figures = {"fig1": {}, "fig2": {}, "fig3": {}}
    for env in ordered_envs(g[0] for g in by_group):
        def members(pairs, test_only=False):
            chosen = {label(a, n): by_group[(env, a, n)] for a, n in pairs if (env, a, n) in by_group}
            if test_only:
                chosen = {k: split_seeds(v)[1] for k, v in chosen.items()}
            return {k: v for k, v in chosen.items() if v}
        plans = {"fig1": members([("PDDPG", "none"), ("DDPG", "none")]),
                 "fig2": members([("PDDPG", n) for n in NOISES])}
        noise = best_noise(by_group, env)
        if noise:
            plans["fig3"] = members([("PDDPG", noise), ("DDPG", noise), ("DDPG", "none")], test_only=True)
        for name, chosen in plans.items():
            if len(chosen) >= 2:
                figures[name][env] = chosen
    return figures


FIGURE_TITLES = {"fig1": "Fig. 1: PDDPG vs DDPG, no noise", "fig2": "Fig. 2: PDDPG under each noise",
                 "fig3": "Fig. 3: PDDPG with its best noise (chosen on even seeds) vs DDPG; odd (test) seeds"}


def paper_figures(by_group: dict, out: str) -> list[str]:
    """Writes fig1/2/3_<curve>.png into `out` (finished runs only in by_group); the paths written."""
    written = []
    for name, panels in paper_panels(by_group).items():
        if not panels:
            continue
        for key in CURVES:
            with_key = {env: {k: v for k, v in m.items() if len(curve(v, key)[0])} for env, m in panels.items()}
            with_key = {env: m for env, m in with_key.items() if m}
            if with_key:
                path = os.path.join(out, f"{name}_{key}.png")
                curves_figure(path, with_key, key, FIGURE_TITLES[name])
                written.append(path)
    return written


def interval_figure(path: str, estimates: dict, xlabel: str, title: str, reference: float | None = None) -> None:
    """Each estimate (a stats.Estimate) as a point with its 95% interval, one row each, as rliable's
    plot_interval_estimates draws them; `reference` draws a vertical line (0.5: no improvement)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(estimates)
    fig, ax = plt.subplots(figsize=(7, 0.45 * len(names) + 1.3))
    for i, name in enumerate(names):
        e = estimates[name]
        low, high = (e.low, e.high) if np.isfinite([e.low, e.high]).all() else (e.value, e.value)
        ax.plot([low, high], [i, i], color=f"C{i % 10}", linewidth=6, alpha=0.5, solid_capstyle="butt")
        ax.plot([e.value], [i], "|", color="k", markersize=14)
    if reference is not None:
        ax.axvline(reference, color="gray", linestyle="--", linewidth=1)
    ax.set_yticks(range(len(names)), names)
    ax.invert_yaxis()
    ax.set(xlabel=xlabel, title=title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def trained_on(runs: list[Run]) -> str:
    """One line: the devices, JAX versions and commits the runs' sessions record (rundir.sessions)."""
    from pddpg_jax import provenance, rundir

    recorded = [rundir.sessions(r.path) for r in runs]
    return provenance.summary([s for each in recorded for s in each], sum(not each for each in recorded))


def summary(by_group: dict, missing: list[Run]) -> list[str]:
    """Markdown: where the runs trained, per group the final scores (median with its order-statistic
    interval, IQM with its bootstrap interval), per env and noise PDDPG's improvement on DDPG, the
    missing runs, and per score the finished runs dropped from it and why (by_group: finished runs)."""
    from pddpg_jax import stats

    lines = [trained_on([r for runs in by_group.values() for r in runs] + list(missing)), "",
             "| env | algorithm | noise | seeds | final reward history: median [95% CI] | IQM [95% CI] | "
             "final eval return: median [95% CI] | IQM [95% CI] |", "|---|---|---|---|---|---|---|---|"]
    dropped: dict = {key: [] for key in ("reward_history", "eval_return")}
    for (env, algo, noise), runs in sorted(by_group.items()):
        cells = []
        for key in dropped:
            usable, left_out = usable_and_dropped(runs, key)
            dropped[key] += left_out
            scores = final(usable, key)
            cells += [str(stats.median(scores)), str(stats.iqm(scores))] if len(scores) > 1 else \
                     [f"{scores[0]:.1f} (1 seed)" if len(scores) else "-", "-"]
        lines.append(f"| {env} | {algo} | {noise} | {len(runs)} | " + " | ".join(cells) + " |")
    lines += ["", "Probability that a PDDPG run's final reward history beats a DDPG run's, same env and noise "
              "(0.5: no difference), with its 95% score interval (all finished seeds with a reward history):", "",
              "| env | noise | P(PDDPG > DDPG) [95% CI] |", "|---|---|---|"]
    for env, algo, noise in sorted(by_group):
        if algo == "PDDPG" and (env, "DDPG", noise) in by_group:
            x, y = (final(usable_and_dropped(by_group[(env, a, noise)], "reward_history")[0]) for a in ("PDDPG", "DDPG"))
            lines.append(f"| {env} | {noise} | {stats.probability_of_improvement(x, y).fmt()} |")
    return (lines + [""] + missing_lines(missing) + dropped_lines(dropped["reward_history"], " (final reward history)")
            + dropped_lines(dropped["eval_return"], " (final eval return)"))


class PlotError(Exception):
    """Why nothing was drawn, in one line (exit 2 at the command line)."""


STOPPED_HINT = "a grid stopped before its end: --stopped reads it at the last env step all its runs reached"


def figures_and_summary(paths: list[str], out: str | None = None, stopped: bool = False) -> str:
    """The paper's figures and summary.md for the runs at or below `paths`, written to `out` (default: the first
    path); returns the summary and what was written, to print. With `stopped`, a task none of whose runs finished
    is read where its grid stopped (read_stopped), and the summary says so. A PlotError says why nothing could be
    drawn."""
    from pddpg_jax import rundir
    from pddpg_jax.config import ConfigError

    missing_paths = [path for path in paths if not os.path.isdir(path)]
    if missing_paths:
        raise PlotError(f"{missing_paths[0]!r} is not a directory")
    out = out or paths[0]
    problem = rundir.why_unwritable(out)  # before the seconds of reading and drawing
    if problem:
        raise PlotError(f"--out {out!r} cannot be written: {problem}; choose --out DIR")
    unreadable: list = []  # runs whose metrics.jsonl does not parse (a line torn by a kill): listed, not fatal
    try:
        found = find_runs(paths, unreadable)
        why = pooling_refusal(found)
        found, read_at = read_stopped(found) if stopped else (found, {})
        runs, missing = finished_and_missing(found)
    except (rundir.RunDirError, ConfigError) as e:  # a run's config.yaml damaged, or edited into nonsense
        raise PlotError(str(e)) from None
    if why:
        raise PlotError(why)
    if not runs:
        raise PlotError(f"no finished run (config.yaml, and metrics.jsonl up to train.total_steps) under "
                        f"{', '.join(paths)}" + (f"; {len(missing)} unfinished" if missing else "")
                        + (f" ({STOPPED_HINT})" if missing and not stopped else ""))
    os.makedirs(out, exist_ok=True)
    by_group = groups(runs)
    written = paper_figures(by_group, out)
    lines = stopped_lines(read_at) + summary(by_group, missing) + unreadable_lines(unreadable)
    with open(os.path.join(out, "summary.md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    return ("\n".join(lines) + f"\n\n{len(runs)} finished runs in {len(by_group)} groups, {len(missing)} unfinished; "
            f"wrote {', '.join(written + [os.path.join(out, 'summary.md')])}")

"""pddpg_jax.plotting's figures: one panel per env in one figure per paper figure, labelled as the runs
were configured; Fig. 3 draws its chosen noise on the seeds that did not choose it."""
from helpers import fake_run_dir
from pddpg_jax import plotting as plot
from pddpg_jax.plotting import Run


def run(env, algo, noise, seed, level, epoch_steps=2000, epochs=4):
    rows = [{"env_steps": epoch_steps * (i + 1), "epoch": i + 1.0, "reward_history": float(level)} for i in range(epochs)]
    return Run(env, algo, noise, seed, rows, f"{env}/{algo}-{noise}/seed{seed}", epoch_steps, epoch_steps * epochs)


def test_each_paper_figure_has_one_panel_per_env_paper_tasks_first():
    runs = [run(env, algo, noise, seed, 100.0 * (noise == "ou") + seed % 2)
            for env in ("fast", "walker2d", "hopper") for algo in ("PDDPG", "DDPG") for noise in plot.NOISES
            for seed in range(4)]
    panels = plot.paper_panels(plot.groups(runs))
    assert list(panels["fig1"]) == ["hopper", "walker2d", "fast"]  # the paper's order, then the rest
    assert list(panels["fig1"]["hopper"]) == ["PDDPG", "DDPG"]
    assert list(panels["fig2"]["hopper"]) == ["PDDPG", "PDDPG + gaussian", "PDDPG + ou", "PDDPG + adaptive"]
    fig3 = panels["fig3"]["walker2d"]
    assert list(fig3) == ["PDDPG + ou", "DDPG + ou", "DDPG"]
    assert all(r.seed % 2 == 1 for runs in fig3.values() for r in runs)  # the test seeds only


def test_panels_say_return_and_the_configured_epoch():
    members = {"PDDPG": [run("hopper", "PDDPG", "none", 0, 1.0, epoch_steps=500)]}
    assert plot.panel_labels("hopper", members) == {"title": "hopper", "xlabel": "epoch (500 env steps)",
                                                    "ylabel": "return"}
    assert plot.epoch_label([run("hopper", "PDDPG", "none", 0, 1.0)]) == "epoch (2,000 env steps)"


def test_the_figures_are_written(tmp_path):
    runs = [run(env, algo, noise, seed, seed) for env in ("hopper", "ant") for algo in ("PDDPG", "DDPG")
            for noise in plot.NOISES for seed in range(4)]
    written = plot.paper_figures(plot.groups(runs), str(tmp_path))
    assert sorted(p.rsplit("/", 1)[1] for p in written) == ["fig1_reward_history.png", "fig2_reward_history.png",
                                                            "fig3_reward_history.png"]
    assert all((tmp_path / p.rsplit("/", 1)[1]).stat().st_size > 0 for p in written)
    path = tmp_path / "iqm.png"
    plot.interval_figure(str(path), {"a": plot_estimate(0.4), "b": plot_estimate(0.6)}, "IQM", "t", reference=0.5)
    assert path.stat().st_size > 0


def plot_estimate(v):
    from pddpg_jax.stats import Estimate
    return Estimate(v, v - 0.1, v + 0.1)


def test_curves_are_compared_at_env_steps_not_epoch_numbers():
    """Two runs of 1,000 and 2,000 env steps an epoch: by epoch number, their epoch 2 is 2,000 and 4,000
    env steps (the old comparison matched those); by env steps only the points both logged meet."""
    short, long_ = run("ant", "PDDPG", "none", 0, 1.0, epoch_steps=1000), run("ant", "PDDPG", "none", 1, 2.0)
    steps, values = plot.curve([short, long_], "reward_history", x="env_steps")
    assert list(steps) == [2000, 4000] and values.shape == (2, 2)
    assert list(plot.curve([short, long_], "reward_history")[0]) == [1.0, 2.0, 3.0, 4.0]  # epochs: not comparable


def test_a_run_without_a_score_is_dropped_with_why():
    """No reward history at all; a reward history that turns null after finite values (a NaN written as
    null: diverged); an eval return that goes NaN; eval returns null between evaluations (not dropped)."""
    ok = run("hopper", "PDDPG", "none", 0, 1.0)
    empty = ok._replace(rows=[{**r, "reward_history": None} for r in ok.rows], seed=1)
    diverged = ok._replace(rows=[{**r, "reward_history": None if r["env_steps"] >= 6000 else 1.0} for r in ok.rows],
                           seed=2)
    evals = ok._replace(rows=[{**r, "eval_return": [None, 5.0, None, float("nan")][i]} for i, r in enumerate(ok.rows)])
    usable, dropped = plot.usable_and_dropped([ok, empty, diverged], "reward_history")
    assert usable == [ok] and [(r.seed, why) for r, why in dropped] == [
        (1, "no reward_history rows"), (2, "diverged: reward_history null from env step 6,000 on")]
    assert plot.unusable(evals, "eval_return") == "diverged: eval_return NaN from env step 8,000 on"
    assert plot.unusable(evals._replace(rows=evals.rows[:3]), "eval_return") is None
    lines = "\n".join(plot.summary(plot.groups([ok, empty, diverged]), []))
    assert "Dropped runs (final reward history): 2 finished" in lines and "| hopper | PDDPG | none | 2 | diverged" in lines


def test_the_summary_says_why_an_interval_is_missing():
    """One seed a side: the P(PDDPG > DDPG) cell reads 'n/a (1 seed a side)', not '[-inf, inf]'."""
    runs = [run("hopper", algo, "none", 0, level) for algo, level in (("PDDPG", 2.0), ("DDPG", 1.0))]
    text = "\n".join(plot.summary(plot.groups(runs), []))
    assert "| hopper | none | 1.00 [n/a (1 seed a side)] |" in text and "inf" not in text


def test_runs_whose_configs_differ_are_refused_in_one_line(tmp_path, capsys):
    """python -m pddpg_jax.plot on two seeds of one variant whose replay.alpha differ: one line naming the
    field and the runs, exit 2, nothing written."""
    import json

    import yaml
    from pddpg_jax.cli_config import compose
    from pddpg_jax.commands import plot as command
    for seed, alpha in ((0, 0.6), (1, 0.0)):
        path = tmp_path / f"hopper/pddpg-none/seed{seed}"
        path.mkdir(parents=True)
        cfg = compose(["env=hopper", "preset=paper", "algo=pddpg", "noise=none", f"seed={seed}", "train.total_steps=2000",
                       f"replay.alpha={alpha}"])
        (path / "config.yaml").write_text(yaml.safe_dump(cfg))
        (path / "metrics.jsonl").write_text(json.dumps({"env_steps": 2000, "reward_history": 1.0}) + "\n")
    assert command.main([str(tmp_path), "--out", str(tmp_path / "figures")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: runs of hopper PDDPG none differ in replay.alpha: "), err
    assert "seed1" in err[0] and "seed0" in err[0] and not (tmp_path / "figures").exists()


def test_a_stopped_grid_is_read_at_the_last_env_step_all_its_runs_reached():
    """A task none of whose runs finished (its call's deadline stopped the grid) is read where the
    shortest run stopped: rows beyond are not scored, so no run is scored further along than another;
    a task with a finished run keeps its unfinished runs missing."""
    def stopped_run(seed, epochs, env="hopper"):
        r = run(env, "PDDPG", "none", seed, 0.0, epochs=epochs)
        rows = [{**row, "reward_history": float(row["epoch"]), "eval_return": 10.0 * row["epoch"] if row["epoch"] in (1, 3)
                 else None} for row in r.rows]
        return r._replace(rows=rows, total_steps=2000 * 5)
    hopper = [stopped_run(0, 3), stopped_run(1, 4)]
    ant = [stopped_run(0, 5, "ant"), stopped_run(1, 2, "ant")]
    runs, stopped = plot.read_stopped(hopper + ant)
    assert stopped == {"hopper": plot.Stopped(6000, 10000, 6000)}
    read, missing = plot.finished_and_missing(runs)
    assert [(r.env, r.seed) for r in missing] == [("ant", 1)]
    assert list(plot.final([r for r in read if r.env == "hopper"])) == [3.0, 3.0]  # seed 1's 4th epoch not read
    assert list(plot.final([r for r in read if r.env == "hopper"], "eval_return")) == [30.0, 30.0]
    line = plot.stopped_lines(stopped)[0]
    assert "hopper at 6,000 of 10,000 env steps (60.0%; its last evaluation at 6,000)" in line
    assert plot.read_stopped(ant) == (ant, {})


def test_the_plot_command_reads_a_stopped_grid_only_when_asked(tmp_path, capsys):
    from pddpg_jax.commands.plot import main
    for algo in ("pddpg", "ddpg"):
        for seed in range(2):
            fake_run_dir(tmp_path / "hopper" / f"{algo}-none" / f"seed{seed}", "hopper", algo, "none", seed,
                         [1.0, 2.0, 3.0][:2 + seed], 8000)
    assert main([str(tmp_path)]) == 2
    assert "4 unfinished (a grid stopped before its end: --stopped reads it" in capsys.readouterr().err
    assert main([str(tmp_path), "--stopped"]) == 0
    summary = (tmp_path / "summary.md").read_text()
    assert "hopper at 4,000 of 8,000 env steps (50.0%" in summary and "| hopper | PDDPG | none | 2 |" in summary

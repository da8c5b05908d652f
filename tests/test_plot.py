"""pddpg_jax.plotting's figures: one panel per env in one figure per paper figure, labelled as the runs
were configured; Fig. 3 draws its chosen noise on the seeds that did not choose it."""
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

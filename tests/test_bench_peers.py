"""experiments/bench_peers.py's own pieces: the device_put_replicated shim, the peers' settings and
the report. (A real peer run takes minutes on a CPU even at a toy size: run by hand, see its docstring.)"""
import json
import pathlib
import sys

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).parents[1] / "experiments"))
import bench_peers  # noqa: E402


def test_the_shim_replicates_every_leaf_on_a_new_leading_axis():
    tree = {"w": jnp.arange(6.0).reshape(2, 3), "step": jnp.int32(7)}
    out = bench_peers.one_device_shim(tree, jax.local_devices() * 3)
    assert out["w"].shape == (3, 2, 3) and out["step"].shape == (3,)
    for copy in out["w"]:
        np.testing.assert_array_equal(copy, tree["w"])


def test_the_issue_names_ppo_for_three_envs_and_sac_for_two():
    agents = {env: bench_peers.PEER_SETTINGS[env][0] for env in ("ant", "humanoid", "halfcheetah", "hopper", "walker2d")}
    assert agents == {"ant": "ppo", "humanoid": "ppo", "halfcheetah": "ppo", "hopper": "sac", "walker2d": "sac"}


def test_budgets_scale_or_are_replaced_and_small_shrinks_the_batch_shapes():
    published = bench_peers.PEER_SETTINGS["hopper"][1]["num_timesteps"]
    assert bench_peers.peer_settings("hopper", None, 0.5, False)[1]["num_timesteps"] == published // 2
    agent, small = bench_peers.peer_settings("ant", 4096, 1.0, True)
    assert agent == "ppo" and small["num_timesteps"] == 4096 and small["num_envs"] == 16
    assert bench_peers.PEER_SETTINGS["ant"][1]["num_envs"] == 4096  # the table itself is untouched


def test_the_summary_has_one_row_per_env_and_agent_with_final_and_best(tmp_path):
    rows = [{"env": "ant", "agent": a, "env_steps": s, "seconds": s / 100, "eval_return": r}
            for a, points in {"ppo": [(0, 1.0), (1000, 5.0), (2000, 3.0)], "pddpg": [(1000, 2.0)]}.items()
            for s, r in points]
    lines = bench_peers.summary_lines(rows)
    assert lines[2:] == ["| ant | ppo | 1 | 3.0 | 5.0 | 2,000 | 20 |", "| ant | pddpg | 1 | 2.0 | 2.0 | 1,000 | 10 |"]
    bench_peers.plot(str(tmp_path), "ant", rows)
    assert (tmp_path / "ant.png").stat().st_size > 0


def test_the_goals_compare_with_the_peer_by_its_kind():
    row = lambda env, agent, seconds, value: {"env": env, "agent": agent, "env_steps": 0, "seconds": seconds,  # noqa: E731
                                              "eval_return": value}
    rows = [row("ant", "ppo", 50, 1000.0), row("ant", "ppo", 100, 3000.0),  # PPO: 3000 at 100 s
            row("ant", "pddpg", 30, 2000.0), row("ant", "pddpg", 45, 3100.0), row("ant", "pddpg", 90, 3500.0),
            row("hopper", "sac", 200, 2000.0),  # SAC: 2000 at 200 s
            row("hopper", "pddpg", 150, 2500.0), row("hopper", "pddpg", 250, 1000.0),
            row("humanoid", "ppo", 100, 5000.0), row("humanoid", "pddpg", 40, 6000.0), row("humanoid", "pddpg", 90, 4000.0)]
    lines = bench_peers.goal_lines(rows)
    assert lines[2] == "| ant | ppo 3000.0 (100) | return >= 3000.0 by 50 s | first >= 3000.0 at 45 s | yes |"
    # SAC: PDDPG's last evaluation within SAC's time counts, not a later one
    assert lines[3] == "| hopper | sac 2000.0 (200) | return > 2000.0 at 200 s | 2500.0 at 150 s | yes |"
    assert lines[4].endswith("| first >= 5000.0 at 40 s | yes |")
    late = [dict(r, seconds=r["seconds"] * 2) if r["agent"] == "pddpg" else r for r in rows]  # twice as slow
    assert all(line.endswith("| no |") for line in bench_peers.goal_lines(late)[2:])


def test_a_bad_seconds_cap_is_one_line(capsys):
    import pytest
    with pytest.raises(SystemExit) as e:
        bench_peers.main(["--pddpg-seconds", "soon", "--out", "/tmp/unused"])
    assert e.value.code == 2 and "'soon': give seconds > 0 or 'peer'" in capsys.readouterr().err


def test_a_dmc_task_races_both_of_playgrounds_peers_with_its_published_configs():
    assert bench_peers.peers_of("dmc/cheetah_run") == ["sac", "ppo"] and bench_peers.peers_of("ant") == ["ppo"]
    # Playground's dm_control_suite_params (playground 0.2.0): SAC 10M steps on CheetahRun, 5M on WalkerWalk; PPO 60M
    budgets = {(env, agent): bench_peers.peer_settings(env, None, 1.0, False, agent)[1]["num_timesteps"]
               for env in ("dmc/cheetah_run", "dmc/walker_walk") for agent in ("sac", "ppo")}
    assert budgets == {("dmc/cheetah_run", "sac"): 10_000_000, ("dmc/cheetah_run", "ppo"): 60_000_000,
                       ("dmc/walker_walk", "sac"): 5_000_000, ("dmc/walker_walk", "ppo"): 60_000_000}
    agent, sac = bench_peers.peer_settings("dmc/cheetah_run", 4096, 1.0, False, "sac")
    assert agent == "sac" and sac["num_timesteps"] == 4096 and sac["network_factory"] == {"q_network_layer_norm": True}


def test_train_kwargs_build_playgrounds_networks_and_wrapper_and_drop_what_brax_lacks():
    from mujoco_playground import wrapper
    _, sac = bench_peers.peer_settings("dmc/cheetah_run", None, 1.0, False, "sac")
    kwargs = bench_peers.train_kwargs("sac", sac, dmc=True)
    assert "num_resets_per_eval" in sac and "num_resets_per_eval" not in kwargs  # Brax's SAC has no such argument
    assert kwargs["network_factory"].keywords == {"q_network_layer_norm": True}
    assert kwargs["wrap_env_fn"] is wrapper.wrap_for_brax_training
    _, ppo = bench_peers.peer_settings("dmc/cheetah_run", None, 1.0, False, "ppo")
    assert bench_peers.train_kwargs("ppo", ppo, dmc=True)["num_resets_per_eval"] == 10
    assert "wrap_env_fn" not in bench_peers.train_kwargs("sac", bench_peers.PEER_SETTINGS["hopper"][1], dmc=False)


def test_each_peer_of_an_env_has_its_own_goal_line():
    row = lambda agent, seconds, value: {"env": "dmc/walker_walk", "agent": agent, "env_steps": 0,  # noqa: E731
                                         "seconds": seconds, "eval_return": value}
    rows = [row("sac", 100, 900.0), row("ppo", 50, 400.0), row("pddpg", 20, 500.0), row("pddpg", 90, 950.0)]
    lines = bench_peers.goal_lines(rows)[2:]
    assert lines == ["| dmc/walker_walk | sac 900.0 (100) | return > 900.0 at 100 s | 950.0 at 90 s | yes |",
                     "| dmc/walker_walk | ppo 400.0 (50) | return >= 400.0 by 25 s | first >= 400.0 at 20 s | yes |"]


def test_a_dmc_peer_without_playground_installed_is_one_line(capsys, monkeypatch):
    import pytest
    from pddpg_jax import env_registry
    monkeypatch.setattr(env_registry.importlib.util, "find_spec", lambda name: None)
    with pytest.raises(SystemExit) as e:
        bench_peers.main(["--envs", "dmc/walker_walk", "--out", "/tmp/unused"])
    err = capsys.readouterr().err
    assert e.value.code == 2 and "env=dmc/walker_walk needs the mujoco_playground package: pip install -e '.[dmc]'" in err


def test_over_seeds_the_summary_gives_the_median_and_mean_of_each_seeds_last_evaluation_and_the_goals_race_the_first():
    row = lambda agent, seed, steps, seconds, value: {"env": "dmc/walker_walk", "agent": agent, "seed": seed,  # noqa: E731
                                                      "env_steps": steps, "seconds": seconds, "eval_return": value}
    rows = [row("sac", 0, 0, 10, 5.0), row("sac", 0, 1000, 100, 900.0), row("pddpg", 0, 1000, 50, 950.0),
            row("sac", 1, 0, 8, 6.0), row("sac", 1, 1000, 80, 700.0), row("pddpg", 1, 1000, 60, 10.0),
            row("sac", 2, 0, 9, 4.0), row("sac", 2, 1000, 90, 800.0)]
    lines = bench_peers.summary_lines(rows)
    # SAC's finals 900, 700, 800: median 800, its interval at 3 seeds the range (covering 75%); mean 800
    # (the old cell, the mean's t interval 800 [551.6, 1048.4], covers 82-89% on bimodal returns)
    assert lines[2] == ("| dmc/walker_walk | sac | 3 | 800.0 [700.0, 900.0] (the range: 75.0% coverage); mean 800.0 | "
                        "900.0 | 1,000 | 90 |")
    assert lines[3].startswith("| dmc/walker_walk | pddpg | 2 | 480.0 [10.0, 950.0] (the range: 50.0% coverage); mean")
    # seed 0 races: 950 at 50 s beats SAC's 900 at 100 s (seed 1's pddpg, 10.0, does not count)
    assert bench_peers.goal_lines(rows)[2:] == [
        "| dmc/walker_walk | sac 900.0 (100) | return > 900.0 at 100 s | 950.0 at 50 s | yes |"]


def ppo_env_steps(settings):
    """The env steps Brax's PPO runs (brax/training/agents/ppo/train.py, brax 0.14: num_evals - 1 evaluations
    after the first, each after max(num_resets_per_eval, 1) epochs of ceil(T / (evals x steps x resets))
    training steps of batch x unroll x minibatches x action repeat env steps)."""
    import math
    per = settings["batch_size"] * settings["unroll_length"] * settings["num_minibatches"] * settings["action_repeat"]
    evals, resets = max(settings["num_evals"] - 1, 1), max(settings["num_resets_per_eval"], 1)
    return evals * resets * math.ceil(settings["num_timesteps"] / (evals * per * resets)) * per


def test_ppo_under_a_small_budget_stops_at_the_training_step_nearest_it():
    _, published = bench_peers.peer_settings("dmc/walker_walk", None, 1.0, False, "ppo")
    # Playground's own schedule: 9 evaluations x 10 epochs of one training step, 88.5M env steps for its 60M
    assert ppo_env_steps(published) == 90 * 983_040
    for budget, expected in ((327_200, 983_040), (1_024_000, 983_040), (1_600_000, 2 * 983_040),
                             (5_000_000, 5 * 983_040), (20_000_000, 21 * 983_040), (22_600_000, 24 * 983_040)):
        _, ppo = bench_peers.peer_settings("dmc/walker_walk", budget, 1.0, False, "ppo")
        assert ppo_env_steps(ppo) == expected, budget
        assert ppo["num_evals"] >= min(expected // 983_040, 5) + 1  # a curve, not just the start and the end
        assert {k: v for k, v in ppo.items() if k not in ("num_evals", "num_resets_per_eval", "num_timesteps")} == \
            {k: v for k, v in published.items() if k not in ("num_evals", "num_resets_per_eval", "num_timesteps")}
    # unrefitted, Playground's 10 evaluations x 10 resets would run ninety training steps for 627,200
    assert ppo_env_steps(dict(published, num_timesteps=627_200)) == 90 * 983_040
    # a budget its schedule already fits is left alone
    fits = bench_peers.peer_settings("dmc/walker_walk", 90 * 983_040, 1.0, False, "ppo")[1]
    assert fits == dict(published, num_timesteps=90 * 983_040)


def test_seeds_run_one_after_another_each_agent_with_its_seed_and_the_report_is_written_after_every_run(
        tmp_path, monkeypatch):
    calls = []

    def fake_peer(env, agent, settings, record):
        calls.append((agent, settings["seed"], (tmp_path / "peers.md").read_text().count("| sac |")
                      if (tmp_path / "peers.md").exists() else 0))
        record(0, 1.0, 0.0)
        record(settings["num_timesteps"], 2.0, 100.0 + settings["seed"])

    monkeypatch.setattr(bench_peers, "run_peer", fake_peer)
    monkeypatch.setattr(bench_peers, "playground_settings",
                        lambda task, agent: dict(num_timesteps=10, batch_size=1, unroll_length=1, num_minibatches=1,
                                                 action_repeat=1, num_evals=2, num_resets_per_eval=0))
    assert bench_peers.main(["--envs", "dmc/walker_walk", "--agents", "peer", "--timesteps", "10",
                             "--seeds", "3", "4", "--out", str(tmp_path)]) == 0
    # seed by seed, both agents each; before seed 4's runs, seed 3's SAC was already in peers.md
    assert [c[:2] for c in calls] == [("sac", 3), ("ppo", 3), ("sac", 4), ("ppo", 4)]
    assert [c[2] for c in calls] == [0, 1, 1, 1]
    rows = [json.loads(line) for line in (tmp_path / "curves.jsonl").read_text().splitlines()]
    assert {(r["agent"], r["seed"]) for r in rows} == {("sac", 3), ("ppo", 3), ("sac", 4), ("ppo", 4)}
    report = (tmp_path / "peers.md").read_text()
    assert "| dmc/walker_walk | sac | 2 | 103.5 [" in report and report.count("brax.training.agents.sac") == 1


def test_one_peer_of_a_dmc_task_runs_alone_its_rows_carry_the_budget_and_a_peer_an_env_lacks_is_one_line(
        tmp_path, monkeypatch, capsys):
    import pytest
    ran = []
    monkeypatch.setattr(bench_peers, "run_peer", lambda env, agent, settings, record: (ran.append(agent),
                                                                                        record(8, 1.0, 2.0)))
    assert bench_peers.main(["--envs", "dmc/walker_walk", "--agents", "ppo", "--timesteps", "627200",
                             "--seeds", "0", "--out", str(tmp_path)]) == 0
    row = json.loads((tmp_path / "curves.jsonl").read_text())
    assert ran == ["ppo"] and row["budget"] == 983_040  # PPO's refitted budget, not the asked-for steps
    with pytest.raises(SystemExit) as e:
        bench_peers.main(["--envs", "hopper", "--agents", "ppo", "--out", str(tmp_path)])
    assert e.value.code == 2 and "--agents ppo: hopper's peer is sac (valid: peer, sac, pddpg)" in capsys.readouterr().err

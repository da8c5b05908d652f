"""experiments/dmc_report.py: our last evaluation per task beside the published returns at the same env steps."""
import json
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "experiments"))

import dmc_report  # noqa: E402
import sweep  # noqa: E402


def fake_sweep(path, evaluations):
    """sweep.py's own outputs for one task: evaluations = [(env steps, wall s, [a return per seed]), ...]."""
    path.mkdir(parents=True)
    rows = [{"variant": "base", "seed": i, "env_steps": steps, "wall_time": wall, "eval_return": r}
            for steps, wall, returns in evaluations for i, r in enumerate(returns)]
    sweep.write_outputs(str(path), rows, ["base"])


def test_the_last_evaluation_with_its_median_interval_beside_the_published_curve_at_those_steps(tmp_path):
    fake_sweep(tmp_path / "cheetah_run", [(0, 0.0, [1, 2, 3]), (102_400, 50.0, [10, 20, 30]),
                                         (204_800, 90.0, [100, 110, 120])])
    fake_sweep(tmp_path / "hopper_hop", [(0, 0.0, [0, 0, 1]), (51_200, 40.0, [5, 6, 7])])
    published = {"cheetah_run": {"SAC": dmc_report.Published(
        1_000_000, "budget source", points=((1_000_000, 700.0), (0, 0.0), (409_600, 400.0)), points_source="fig")}}
    lines = dmc_report.report(str(tmp_path), dmc_report.found(str(tmp_path)), published)
    comparison = lines[:lines.index("Sources:")]  # the per-evaluation table below it names the tasks again
    rows = {line.split(" | ")[0][2:]: line.split(" | ") for line in comparison if line.startswith("| ")}
    cheetah = rows["cheetah_run"]
    # 3 seeds at the last evaluation: median 110, its interval the range (75% coverage at 3 seeds), mean 110;
    # the old cell, the mean's t interval (110 [85.2, 134.8]), covers 82-89% on bimodal returns
    assert cheetah[1:5] == ["204,800", "3", "110.0 [100.0, 120.0] (the range: 75.0% coverage); mean 110.0", "2.0"]
    # SAC's curve at 204,800 steps: halfway between (0, 0) and (409,600, 400); at its budget, 700
    assert cheetah[5:7] == ["200.0", "700.0 (1,000,000 steps)"]
    assert cheetah[7] == dmc_report.MISSING  # PPO: no source given
    assert rows["hopper_hop"][1:4] == ["51,200", "3", "6.0 [5.0, 7.0] (the range: 75.0% coverage); mean 6.0"]
    assert all(dmc_report.MISSING in c for c in rows["hopper_hop"][5:9])
    assert "- cheetah_run SAC: budget 1,000,000 env steps (budget source); returns: fig" in lines


def test_each_tasks_run_is_named_by_its_sweep_reports_date_commit_device_and_command(tmp_path):
    fake_sweep(tmp_path / "cheetah_run", [(0, 0.0, [1, 2]), (12_800, 10.0, [3, 4])])
    fake_sweep(tmp_path / "hopper_hop", [(0, 0.0, [1, 2]), (12_800, 10.0, [3, 4])])
    with open(tmp_path / "cheetah_run" / "sweep.md") as f:
        head = [next(f).strip() for _ in range(3)]
    os.remove(tmp_path / "hopper_hop" / "sweep.md")
    lines = dmc_report.report(str(tmp_path), ["cheetah_run", "hopper_hop"])
    runs = lines[lines.index("Runs:") + 1:lines.index("Sources:") - 1]
    assert head[0].startswith("# Sweep: ") and "commit" in head[0] and head[1].startswith("device: ")
    assert runs == ["- cheetah_run: " + "; ".join([head[0][2:], *head[1:]]),
                    "- hopper_hop: no sweep.md, so its date, commit, device and command are unknown"]


def test_a_missing_task_is_one_line_and_exit_2(tmp_path, capsys):
    fake_sweep(tmp_path / "cheetah_run", [(0, 0.0, [1, 2]), (12_800, 10.0, [3, 4])])
    assert dmc_report.main([str(tmp_path), "--tasks", "walker_walk"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"error: no {tmp_path}/walker_walk/sweep.csv (found: cheetah_run)"


def test_measured_peers_sit_beside_ours_at_sacs_env_steps_over_their_seeds(tmp_path, capsys):
    fake_sweep(tmp_path / "cheetah_run", [(0, 0.0, [1, 2, 3]), (102_400, 50.0, [10, 20, 30]),
                                         (204_800, 90.0, [100, 110, 120]), (307_200, 130.0, [500, 500, 500])])
    peers = tmp_path / "peers" / "cheetah_run"
    peers.mkdir(parents=True)
    rows = []
    for seed, (sac, ppo) in enumerate([(200.0, 50.0), (220.0, 60.0), (240.0, 70.0)]):
        rows += [{"env": "dmc/cheetah_run", "agent": "sac", "seed": seed, "env_steps": 0, "seconds": 5, "eval_return": 1.0},
                 {"env": "dmc/cheetah_run", "agent": "sac", "seed": seed, "env_steps": 205_000, "seconds": 60 + seed,
                  "eval_return": sac},
                 {"env": "dmc/cheetah_run", "agent": "ppo", "seed": seed, "env_steps": 983_040, "seconds": 30,
                  "eval_return": ppo}]
    rows.append({"env": "dmc/cheetah_run", "agent": "pddpg", "seed": 0, "env_steps": 205_000, "seconds": 1,
                 "eval_return": 9999.0})  # bench_peers' own PDDPG rows are not the peers
    # runs stopped by a time limit end short of their budget: seed 3's SAC, seed 4's PPO (which has a budget)
    rows += [{"env": "dmc/cheetah_run", "agent": "sac", "seed": 3, "env_steps": 0, "seconds": 5, "eval_return": 1.0},
             {"env": "dmc/cheetah_run", "agent": "sac", "seed": 3, "env_steps": 100_000, "seconds": 9, "eval_return": 5.0},
             {"env": "dmc/cheetah_run", "agent": "ppo", "seed": 4, "env_steps": 0, "seconds": 5, "eval_return": 1.0,
              "budget": 983_040}]
    (peers / "curves.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    (peers / "peers.md").write_text("# bench_peers: 2026-12-22 00:10 UTC, commit abc1234\ndevice: H100\ncommand: `x`\n")
    out = tmp_path / "dmc.md"
    assert dmc_report.main([str(tmp_path), "--tasks", "cheetah_run", "--peers", str(peers / "curves.jsonl"),
                            "--out", str(out)]) == 0
    lines = out.read_text().splitlines()
    measured = [line for line in lines[:lines.index("Peer runs:")] if line.startswith("| cheetah_run")]
    # ours at our last evaluation within SAC's 205,000 steps (204,800, not 307,200); each the median and its
    # interval (at 3 seeds the range) and the mean
    rng = "(the range: 75.0% coverage)"
    assert measured == [f"| cheetah_run | 204,800 | 110.0 [100.0, 120.0] {rng}; mean 110.0 (3 seeds) | "
                        f"220.0 [200.0, 240.0] {rng}; mean 220.0 (3 seeds) | "
                        f"60.0 [50.0, 70.0] {rng}; mean 60.0 (3 seeds, 983,040 steps) | 90, 61, 30 |"]
    assert f"- {peers / 'curves.jsonl'}: bench_peers: 2026-12-22 00:10 UTC, commit abc1234; device: H100; command: `x`" in lines
    assert dmc_report.main([str(tmp_path), "--peers", str(tmp_path / "nope.jsonl")]) == 2
    assert capsys.readouterr().err.strip().endswith(f"error: --peers {tmp_path / 'nope.jsonl'}: no such file")


def test_every_seed_left_out_is_listed_with_why(tmp_path):
    """A peer's seed stopped by a time limit (left out of the measured table) and a seed of ours whose
    eval return is NaN at an evaluation (left out of its interval): each listed, with why (the old
    report left both out without a line)."""
    fake_sweep(tmp_path / "cheetah_run", [(0, 0.0, [1, 2, 3]), (102_400, 50.0, [10, 20, float("nan")])])
    rows = [{"env": "dmc/cheetah_run", "agent": "sac", "seed": s, "env_steps": steps, "seconds": 5, "eval_return": 7.0}
            for s, steps in ((0, 0), (0, 100_000), (1, 0), (1, 50_000))]
    peers = dmc_report.load_peers([]) or {"cheetah_run": {"SAC": rows}}
    lines = dmc_report.report(str(tmp_path), ["cheetah_run"], peers=peers)
    assert "Dropped seeds: 2, left out of the numbers they would enter:" in lines
    assert "| cheetah_run | SAC | 1 | stopped at 50,000 of 100,000 env steps (a time limit) |" in lines
    assert "| cheetah_run | ours | 2 | diverged: eval return NaN at env step 102,400 |" in lines

"""experiments/paper_report.py on made-up grids whose answer is known: with no effect at all it must
claim nothing (each directional claim, and the family of them, held on at most 5% of null grids), with a
known effect it must find it at the power its table states, and runs it must not pool it refuses.

Two kinds of grid: run directories' rows (plot.Run), read as the report reads them, and many grids at
once as arrays (paper_report.Scores, simulated in numpy), so that rates are measured on hundreds of
grids in seconds. Rates get a Monte-Carlo allowance of 3 sds, fixed before looking."""
import os
import pathlib
import subprocess
import sys

import numpy as np
import pytest
import yaml

from pddpg_jax import stats
from pddpg_jax.plotting import NOISES, PAPER_TASKS, Run, groups

ROOT = pathlib.Path(__file__).parents[1]
sys.path.insert(0, str(ROOT / "experiments"))
import paper_report  # noqa: E402
from helpers import fake_run_dir  # noqa: E402

REPS = 400  # bootstrap replications (IQM) in these tests (the report's default is 2,000)
PERMS = 999  # permutations of a cross-fitted test (the report's 2,000): their p-values reach 1 / 1,000, below Holm's 0.05 / 15
EPOCHS = 20
SPAN = 1000.0
# Every task on [random, random + 1000]; ant's returns are all negative, as a falling ant's can be.
BOUNDS = {t: (-3000.0 if t == "ant" else 0.0, (-3000.0 if t == "ant" else 0.0) + SPAN) for t in PAPER_TASKS}


def run(env, algo, noise, seed, curve, total=EPOCHS * 2000):
    rows = [{"env_steps": 2000 * (i + 1), "epoch": i + 1.0, "reward_history": float(v)} for i, v in enumerate(curve)]
    return Run(env, algo, noise, seed, rows, f"{env}/{algo}-{noise}/seed{seed}", 2000, total)


def grid(rng, sd, effect=lambda task, algo, noise, seed: 0.0, fall=lambda task, algo: 0.0, seeds=10, wobble=None):
    """All 8 variants x `seeds` seeds on the ten tasks: each run's reward history rises to
    level = the task's midpoint + effect(...) + N(0, sd), then falls by fall(task, algo) over the
    second half; each epoch adds N(0, wobble), by default sd / 3."""
    by_group = {}
    t = np.arange(1, EPOCHS + 1) / EPOCHS
    for task in PAPER_TASKS:
        low, _ = BOUNDS[task]
        for algo in ("PDDPG", "DDPG"):
            for noise in NOISES:
                runs = []
                for seed in range(seeds):
                    level = low + SPAN / 2 + effect(task, algo, noise, seed) + rng.normal(0, sd)
                    shape = level * np.minimum(1, 2 * t) if low == 0 else level + 0 * t  # ant: flat from the start
                    drop = fall(task, algo) * np.clip(2 * t - 1, 0, 1)
                    runs.append(run(task, algo, noise, seed, shape - drop + rng.normal(0, sd / 3 if wobble is None else wobble, EPOCHS)))
                by_group[(task, algo, noise)] = runs
    return by_group


def verdicts(by_group):
    return {(c.claim.split(" (")[0].rstrip(" *"), c.task): c.verdict
            for c in paper_report.claims(by_group, BOUNDS, perms=PERMS, detectables=False)}


def test_precise_grids_with_no_effect_show_the_absence():
    """Null grids with little spread (0.02 of the span): the equivalence claims are held, the
    directional ones are not held by chance, the ant's flat negative curves do not fall."""
    words = verdicts(grid(np.random.default_rng(1), sd=20))
    assert [w for (c, t), w in words.items() if c.startswith("PDDPG's gain over DDPG is marginal")] == ["held"] * 3
    assert words[("noise does not help PDDPG", "inverted_pendulum")] == "held"
    assert words[("ant: DDPG's curve falls", "ant")] == "not held"  # old rule: final < 0.9 * peak, true for -2500
    assert words[("ant: PDDPG's curve holds", "ant")] == "held"
    assert sum(w == "held" for (c, _), w in words.items() if c.startswith("PDDPG learns faster")) <= 1


def test_a_known_effect_is_found():
    """PDDPG 0.3 of the span above DDPG everywhere, noise 0.3 above none, and ant's DDPG falling by
    0.4 of the span, at a spread of 0.05."""
    def effect(task, algo, noise, seed):
        return 300.0 * (algo == "PDDPG") + 300.0 * (noise != "none")
    words = verdicts(grid(np.random.default_rng(2), sd=50, effect=effect, fall=lambda t, a: 400.0 * (a == "DDPG")))
    for task in ("halfcheetah", "humanoidstandup", "hopper", "ant"):
        assert words[("PDDPG learns faster than DDPG", task)] == "held"
    assert words[("ant: DDPG's curve falls", "ant")] == "held"
    assert words[("ant: PDDPG's curve holds", "ant")] == "held"
    assert words[("PDDPG's gain over DDPG is marginal", "walker2d")] == "not held"
    assert words[("noise helps PDDPG", "walker2d")] == "held"
    assert words[("noise does not help PDDPG", "inverted_pendulum")] == "not held"
    assert words[("PDDPG with its best noise is ahead of DDPG with its best noise on 8 of 10 tasks", "all")] == "held"


def test_the_best_noise_is_chosen_on_other_seeds_than_it_is_tested_on():
    """gaussian looks best on the even seeds and is bad on the odd ones, where ou is best; ou is no
    better than none on the even seeds: each half tested under the other's choice finds no gain
    (choosing on the seeds it is tested on would find one)."""
    def effect(task, algo, noise, seed):
        even = seed % 2 == 0
        return {"none": 0.0, "gaussian": 100.0 if even else -300.0, "ou": 0.0 if even else 200.0}.get(noise, -400.0)
    by_group = grid(np.random.default_rng(3), sd=10, effect=effect)
    from pddpg_jax.plotting import best_noise
    assert best_noise(by_group, "walker2d") == "gaussian"  # on the even seeds
    claim = next(c for c in paper_report.claims(by_group, BOUNDS, perms=PERMS, detectables=False)
                 if c.claim.startswith("noise helps") and c.task == "walker2d")
    assert claim.verdict != "held" and "gaussian on even" in claim.numbers, claim
    assert float(claim.numbers.split("P = ")[1].split()[0]) < 0.5, claim  # the choices lose to none


def test_ahead_on_8_of_10_compares_like_with_like():
    """DDPG without noise is poor, but DDPG with noise is better than PDDPG with noise: PDDPG is not
    ahead of DDPG when both get their best noise (against DDPG without noise it would be)."""
    def effect(task, algo, noise, seed):
        return -400.0 if (algo, noise) == ("DDPG", "none") else 100.0 if algo == "DDPG" else 0.0
    words = verdicts(grid(np.random.default_rng(4), sd=20, effect=effect))
    assert words[("PDDPG with its best noise is ahead of DDPG with its best noise on 8 of 10 tasks", "all")] \
        == "not held"


def test_aggregate_uses_the_fixed_bounds_not_the_runs():
    """Every run of every task ends at 0.6 of its span (a fixed bound away from min and max)."""
    by_group = grid(np.random.default_rng(5), sd=1e-6, effect=lambda *a: 100.0)
    scores, tasks = paper_report.aggregate(by_group, BOUNDS, reps=REPS)
    assert tasks == list(PAPER_TASKS)
    assert set(scores) == {f"{a} {n}" for a in ("DDPG", "PDDPG") for n in NOISES}
    for e in scores.values():
        assert e.value == pytest.approx(0.6, abs=1e-3) and e.low <= e.value <= e.high
    with pytest.raises(paper_report.MissingBounds, match="no normalisation bounds for task 'hopper'"):
        paper_report.aggregate(by_group, {t: b for t, b in BOUNDS.items() if t != "hopper"}, reps=REPS)


def test_unfinished_runs_are_missing_not_final():
    """A run cut off at half its steps is left out of the claims and listed as missing."""
    rng = np.random.default_rng(6)
    by_group = grid(rng, sd=20, effect=lambda t, a, n, s: 300.0 * (a == "PDDPG"))
    runs = [r for rs in by_group.values() for r in rs]
    cut = [r._replace(rows=r.rows[:EPOCHS // 2]) if (r.env, r.algo, r.noise) == ("hopper", "DDPG", "none") else r
           for r in runs]  # DDPG's first half is PDDPG-like: read as final, it would hide the gap
    finished, missing = paper_report.finished_and_missing(cut)
    assert len(missing) == 10 and all(r.env == "hopper" and r.algo == "DDPG" and r.noise == "none" for r in missing)
    words = verdicts(groups(finished))
    assert words[("PDDPG learns faster than DDPG", "hopper")] == "unclear"  # no DDPG runs left
    assert words[("PDDPG learns faster than DDPG", "halfcheetah")] == "held"
    lines = paper_report.missing_lines(missing)
    assert "10 unfinished" in lines[0] and "| hopper | DDPG | none | 3 | 20,000 | 40,000 |" in "\n".join(lines)


def report_cli(*args):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}  # this checkout's pddpg_jax, not another installed one
    return subprocess.run([sys.executable, str(ROOT / "experiments" / "paper_report.py"), *map(str, args)],
                          capture_output=True, text=True, timeout=300, env=env)


def test_the_report_reads_run_directories_and_leaves_out_the_toy_env(tmp_path):
    """From files: a finished and an unfinished hopper run, a `fast` run; the report names what it
    left out and states the seeds' pairing, and a missing bound is one line and exit 2."""
    fake_run_dir(tmp_path / "hopper/pddpg-none/seed0", "hopper", "pddpg", "none", 0, [10, 20, 30], 6000)
    fake_run_dir(tmp_path / "hopper/pddpg-none/seed1", "hopper", "pddpg", "none", 1, [10, 20], 6000)
    fake_run_dir(tmp_path / "fast/pddpg-none/seed0", "fast", "pddpg", "none", 0, [1, 2, 3], 6000)
    report = "\n".join(paper_report.report([str(tmp_path)], BOUNDS, out=None, reps=REPS, perms=PERMS))
    assert "1 of 10 tasks with finished runs: hopper" in report
    assert "Not among the paper's ten tasks, left out: fast." in report
    assert "| hopper | PDDPG | none | 1 | 4,000 | 6,000 |" in report
    assert "seed k the same key in all 8 variants" in report
    assert "Devices: hopper's runs: Trained on: not recorded: 1 run(s) trained before" in report  # no sessions.jsonl
    assert "the statistics, permutation tests and simulations: this script (numpy) on a CPU" in report
    bounds = tmp_path / "bounds.yaml"
    bounds.write_text(yaml.safe_dump({"tasks": {"walker2d": {"random": 0.0, "reference": 1.0}}}))
    proc = report_cli(tmp_path / "hopper", "--bounds", bounds)
    assert proc.returncode == 2 and proc.stderr.startswith("error: no normalisation bounds for task 'hopper'")
    assert len(proc.stderr.splitlines()) == 1


def test_a_stopped_grid_is_reported_where_it_stopped_only_when_asked(tmp_path):
    """hopper's runs all stopped (at 4,000 and 6,000 of 8,000 env steps): missing by default; with
    stopped=True read at 4,000, and the report's first lines say so."""
    for seed, values in enumerate(([10, 20], [10, 20, 30])):
        fake_run_dir(tmp_path / f"hopper/pddpg-none/seed{seed}", "hopper", "pddpg", "none", seed, values, 8000)
    default = "\n".join(paper_report.report([str(tmp_path)], BOUNDS, out=None, reps=REPS, perms=PERMS))
    assert "0 of 10 tasks with finished runs" in default and "Missing runs: 2 unfinished" in default
    lines = paper_report.report([str(tmp_path)], BOUNDS, out=None, reps=REPS, perms=PERMS, stopped=True)
    assert lines[0].endswith("(1 of 10 tasks with finished runs: hopper)")
    assert lines[2].startswith("Stopped grids, read at the last env step all their runs reached")
    assert "hopper at 4,000 of 8,000 env steps (50.0%; no evaluation by then)" in lines[2]


def test_runs_of_one_seed_twice_or_of_different_lengths_are_refused(tmp_path):
    """A rerun of hopper PDDPG none seed 0 beside the first, then a task whose runs have different
    train.total_steps: pooled, either would change a verdict; each is one line naming the runs, exit 2."""
    fake_run_dir(tmp_path / "a/hopper/pddpg-none/seed0", "hopper", "pddpg", "none", 0, [10, 20, 30], 6000)
    fake_run_dir(tmp_path / "b/hopper/pddpg-none/seed0", "hopper", "pddpg", "none", 0, [1, 2, 3], 6000)
    proc = report_cli(tmp_path, "--bounds", ROOT / "experiments/results/paper/bounds.yaml")
    assert proc.returncode == 2 and len(proc.stderr.splitlines()) == 1, proc.stderr
    assert "the same run twice" in proc.stderr and "a/hopper/pddpg-none/seed0" in proc.stderr \
        and "b/hopper/pddpg-none/seed0" in proc.stderr
    import shutil
    shutil.rmtree(tmp_path / "b")
    fake_run_dir(tmp_path / "a/hopper/ddpg-none/seed0", "hopper", "ddpg", "none", 0, [1, 2, 3, 4], 8000)
    with pytest.raises(paper_report.RefusedRuns, match="train.total_steps=6,000 .*pddpg-none/seed0.*"
                                                       "train.total_steps=8,000 .*ddpg-none/seed0"):
        paper_report.report([str(tmp_path)], BOUNDS, out=None, reps=REPS, perms=PERMS)


def test_runs_whose_configs_differ_beyond_the_seed_are_refused_naming_the_field(tmp_path):
    """Two PDDPG seeds at replay.alpha=0 among PDDPG seeds at 0.6 (pooled, they would move a verdict:
    the old report pooled them): one line naming the field, its values and the runs, exit 2. Runs of
    another train.epoch_steps in the task likewise (their epochs are other env steps)."""
    for seed in range(4):
        fake_run_dir(tmp_path / f"hopper/pddpg-none/seed{seed}", "hopper", "pddpg", "none", seed, [10, 20, 30], 6000,
                     *(["replay.alpha=0"] if seed >= 2 else []))
        fake_run_dir(tmp_path / f"hopper/ddpg-none/seed{seed}", "hopper", "ddpg", "none", seed, [10, 20, 30], 6000)
    proc = report_cli(tmp_path, "--bounds", ROOT / "experiments/results/paper/bounds.yaml")
    assert proc.returncode == 2 and len(proc.stderr.splitlines()) == 1, proc.stderr
    assert "runs of hopper PDDPG none differ in replay.alpha: replay.alpha=0" in proc.stderr, proc.stderr
    assert "pddpg-none/seed2" in proc.stderr and "replay.alpha=0.6" in proc.stderr and "pddpg-none/seed0" in proc.stderr
    import shutil
    shutil.rmtree(tmp_path / "hopper/pddpg-none")
    fake_run_dir(tmp_path / "hopper/pddpg-none/seed0", "hopper", "pddpg", "none", 0, [10, 20, 30], 6000,
                 "train.epoch_steps=1000")
    with pytest.raises(paper_report.RefusedRuns, match="runs of hopper differ in train.epoch_steps: "
                                                       "train.epoch_steps=1,000 .*pddpg-none/seed0"):
        paper_report.report([str(tmp_path)], BOUNDS, out=None, reps=REPS, perms=PERMS)


def test_runs_without_a_score_are_listed_as_dropped_not_read(tmp_path):
    """A finished run that logged no reward history, and one whose reward history turned null (NaN,
    diverged) after finite values: each listed with why, neither scored (the old report dropped the
    first silently and read the second at its last finite value)."""
    fake_run_dir(tmp_path / "hopper/pddpg-none/seed0", "hopper", "pddpg", "none", 0, [10, 20, 30], 6000)
    fake_run_dir(tmp_path / "hopper/pddpg-none/seed3", "hopper", "pddpg", "none", 3, [10, 20, 50], 6000)
    fake_run_dir(tmp_path / "hopper/pddpg-none/seed1", "hopper", "pddpg", "none", 1, [None, None, None], 6000)
    fake_run_dir(tmp_path / "hopper/pddpg-none/seed2", "hopper", "pddpg", "none", 2, [10, 900, None], 6000)
    report = "\n".join(paper_report.report([str(tmp_path)], BOUNDS, out=None, reps=REPS, perms=PERMS))
    assert "Dropped runs: 2 finished but without a score" in report, report
    assert "| hopper | PDDPG | none | 1 | no reward_history rows |" in report
    assert "| hopper | PDDPG | none | 2 | diverged: reward_history null from env step 6,000 on |" in report
    assert "| PDDPG none | 0.04 [" in report  # the IQM of seeds 0 and 3 (30 and 50 of the span), not of 900 too


def test_a_torn_metrics_line_is_listed_as_unreadable(tmp_path):
    """A run killed mid-write leaves half a JSON line: that run is listed as unreadable, the rest reported."""
    fake_run_dir(tmp_path / "hopper/pddpg-none/seed0", "hopper", "pddpg", "none", 0, [10, 20, 30], 6000)
    fake_run_dir(tmp_path / "hopper/pddpg-none/seed1", "hopper", "pddpg", "none", 1, [10, 20, 30], 6000)
    with open(tmp_path / "hopper/pddpg-none/seed1/metrics.jsonl", "a") as f:
        f.write('{"env_steps": 8000, "rew')
    report = "\n".join(paper_report.report([str(tmp_path)], BOUNDS, out=None, reps=REPS, perms=PERMS))
    assert "Unreadable runs: 1" in report and "hopper/pddpg-none/seed1 | metrics.jsonl does not parse" in report
    assert "1 of 10 tasks with finished runs: hopper" in report


def test_the_plot_command_lists_a_torn_run_as_unreadable_too(tmp_path, capsys):
    from pddpg_jax.commands import plot
    fake_run_dir(tmp_path / "hopper/pddpg-none/seed0", "hopper", "pddpg", "none", 0, [10, 20, 30], 6000)
    fake_run_dir(tmp_path / "hopper/pddpg-none/seed1", "hopper", "pddpg", "none", 1, [10, 20, 30], 6000)
    with open(tmp_path / "hopper/pddpg-none/seed1/metrics.jsonl", "a") as f:
        f.write('{"env_steps": 8000, "rew')
    assert plot.main([str(tmp_path), "--out", str(tmp_path / "figures")]) == 0
    summary = (tmp_path / "figures/summary.md").read_text()
    assert "Unreadable runs: 1" in summary and "hopper/pddpg-none/seed1 | metrics.jsonl does not parse" in summary
    assert "1 finished runs in 1 groups" in capsys.readouterr().out


def test_the_committed_bounds_cover_the_ten_tasks():
    bounds = paper_report.load_bounds()
    assert sorted(bounds) == sorted(PAPER_TASKS), "experiments/results/paper/bounds.yaml lacks tasks"
    assert all(reference > random for random, reference in bounds.values())


# --- many grids at once, as arrays (experiments/report_simulation.py) --------------------------------

from report_simulation import (EQUIVALENCE, EQUIVALENCE_TASKS, allowance, at_the_margins, decided,  # noqa: E402
                               fall_of, only, shift_of, simulated, spread_of, true_fall)

FAMILY = ("PDDPG learns faster than DDPG", "ant: DDPG's curve falls", "noise helps PDDPG",
          "PDDPG with its best noise is ahead of DDPG with its best noise on 8 of 10 tasks",
          "PDDPG with its best noise beats DDPG with its best noise, across tasks")


def test_null_grids_hold_no_directional_claim_and_the_family_at_most_5_percent():
    """200 grids without any effect (spread 0.3 of the span, a seed's variants correlated 0.3): each
    directional claim, and any of the 9 (Holm), is held on at most 5%. Without Holm (a planted bug)
    any one is held on about 20%; the old report held one on 6-8%."""
    grids = 200
    words = decided(simulated(np.random.default_rng(0), grids), perms=PERMS)
    directional = {k: v for k, v in words.items() if k[0] in FAMILY}
    assert len(directional) == 9
    for key, (held, _, _) in directional.items():
        assert held.mean() <= 0.05, key
    assert np.mean(np.any([held for held, _, _ in directional.values()], 0)) <= 0.05


def test_the_cross_fitted_tests_keep_their_level():
    """Selection and test on every seed (cross-fitted), 10,000 null grids of one task: the permutation
    tests' one-sided p is below 0.05 on at most 5% (+ 3 Monte-Carlo sds: 0.65 points); here 4%. An exact
    Mann-Whitney test of the cross-fitted runs against the others (a planted bug: it takes them as
    independent draws, but each half's choice leans on the other half's runs) rejects on 6.2% (noise)
    and 7.4% (best v best) of 20,000. 99 permutations: p <= 0.05 has chance 5 / 100 exactly."""
    grids, rejected = 10000, {"noise": [], "best": []}
    rng = np.random.default_rng(1)
    for _ in range(grids // 1000):
        words = decided(only(["walker2d"], simulated(rng, 1000, rho=0.0)), seed=int(rng.integers(1 << 30)), perms=99)
        rejected["noise"].append(words[("noise helps PDDPG", "walker2d")][2] < 0.05)
        rejected["best"].append(words[("PDDPG with its best noise beats DDPG with its best noise, across tasks",
                                       "all")][2] < 0.05)
    for kind, r in rejected.items():
        assert np.mean(r) <= 0.05 + allowance(0.05, grids), kind


STRICT = paper_report.ALPHA / paper_report.FAMILY_SIZE  # Holm's first step: where the cells are stated


def both(rate, *counts):
    """Three Monte-Carlo sds of the gap between two shares at `rate`, measured on `counts` replicates
    each (the cell's own simulation and the test's): how far a reproduced power may land from it."""
    return 3 * np.sqrt(rate * (1 - rate) * sum(1 / c for c in counts))


def test_each_claim_states_its_own_rules_cell():
    """claim_decisions writes each claim's cell from the simulation of that claim's rule, at the runs it
    had and Holm's first step (ahead on 8 of 10: the second, as "across tasks" is held first there), and
    with detectables=False none is simulated. The cell builders are replaced by ones that name
    themselves and their arguments."""
    import functools
    named = {f: functools.partial(lambda name, *a: f"{name}{a}", f)
             for f in ("detectable_p", "detectable_by_simulation", "fall_text", "equivalence_spread")}
    saved = {f: getattr(paper_report, f) for f in named}
    try:
        for f, g in named.items():
            setattr(paper_report, f, g)
        cells = {(d.claim.split(" (")[0], d.task): d.detectable
                 for d in paper_report.claim_decisions(simulated(np.random.default_rng(2), 2), perms=PERMS)}
    finally:
        for f, g in saved.items():
            setattr(paper_report, f, g)
    s, second = STRICT, paper_report.ALPHA / (paper_report.FAMILY_SIZE - 1)
    assert cells[("PDDPG learns faster than DDPG", "hopper")] == f"detectable_p(10, 10, {s})"
    assert cells[("noise helps PDDPG", "walker2d")] == f"detectable_by_simulation('noise', 10, 1, {s}, {PERMS})"
    assert cells[("PDDPG with its best noise is ahead of DDPG with its best noise on 8 of 10 tasks", "all")] == \
        f"detectable_by_simulation('eight', 10, 10, {second}, {PERMS})"
    assert cells[("PDDPG with its best noise beats DDPG with its best noise, across tasks", "all")] == \
        f"detectable_by_simulation('best', 10, 10, {s}, {PERMS})"
    assert cells[("ant: DDPG's curve falls", "ant")].startswith(f"fall_text(10, {EPOCHS}, {s}, ")
    assert cells[("ant: PDDPG's curve holds", "ant")] == f"equivalence_spread('curve', 10, {s}, {EPOCHS})"
    assert cells[("PDDPG's gain over DDPG is marginal", "reacher")] == f"equivalence_spread('marginal', 10, {s})"
    assert cells[("noise does not help PDDPG", "inverted_pendulum")] == f"equivalence_spread('noise', 10, {s})"
    off = paper_report.claim_decisions(simulated(np.random.default_rng(2), 2), perms=99, detectables=False)
    assert {d.detectable for d in off} == {"-"}


def test_the_rank_tests_cell_gives_80_percent_power_where_a_cell_of_2_decimals_gave_85():
    """"Learns faster" states the shift its exact Mann-Whitney test at Holm's first step finds 80% of the
    time at 10 v 10 runs, to 3 decimals; fresh normal runs at that shift reject on 80% (+- 3 Monte-Carlo
    sds of both simulations, 20,000 draws each). The old cell (P(X > Y) to 2 decimals, 0.91, from 1,000
    draws; a planted bug) gave 85%: near 0.9 a P rounded by 0.005 moves the power by 2-3 points."""
    d = shift_of(paper_report.detectable_p(10, 10, STRICT))
    rng = np.random.default_rng(21)
    power = np.mean(stats.mann_whitney(rng.normal(d, 1, (20000, 10)), rng.normal(0, 1, (20000, 10)))[0] < STRICT)
    assert abs(power - 0.8) <= both(0.8, 20000, 20000), (d, power)


def test_learns_faster_and_noise_helps_at_their_cells_effect_are_held_on_80_percent():
    """Grids with exactly a cell's effect, and nothing that moves any other claim (PDDPG's runs without
    noise ahead on halfcheetah; both algorithms' noises ahead of none on walker2d), decided by the
    report in its family: held on 80% (+- 3 Monte-Carlo sds of the test's grids and the cell's)."""
    for task, claim, who, text, grids, cell_grids in (
            ("halfcheetah", "PDDPG learns faster than DDPG", lambda a, n: (a, n) == ("PDDPG", "none"),
             paper_report.detectable_p(10, 10, STRICT), 600, 20000),
            ("walker2d", "noise helps PDDPG", lambda a, n: n != "none",  # the cell from 300 grids (the report's: 1,000)
             paper_report.effect_text(paper_report.detectable_crossfit("noise", 10, STRICT, PERMS, grids=300)), 400, 300)):
        shift = 0.3 * shift_of(text)  # in the span's units: sd 0.3
        scores = simulated(np.random.default_rng(3), grids, rho=0.0,
                           effect=lambda t, a, n: shift * (t == task and who(a, n)))
        held = decided(only([task], scores), perms=PERMS)[(claim, task)][0]
        assert abs(held.mean() - 0.8) <= both(0.8, grids, cell_grids), (claim, text, held.mean())


def test_the_ant_fall_is_found_at_the_stated_power():
    """"DDPG's curve falls" states the fall it finds 80% of the time at the grid's own spread of a run's
    drop (the rule is scale free: the margin over that spread decides it); on flat-topped curves falling
    by that much at that spread it is held on 80% (+- 3 Monte-Carlo sds) of 2,000 grids. The old cell,
    computed with the margin at 0 sd ("0.1 + 1.45 sd", a planted bug), was held on 83-84% where the
    margin is 2.4 sds; the one before it (a noncentral t's "0.1 + 1.31 sd") on 67-72%."""
    grids = 2000
    wobble = 0.03
    scores = simulated(np.random.default_rng(9), 2, sd=0.05, wobble=wobble)
    d = paper_report.drops(scores.curves["ant"][:, paper_report.row("DDPG", "none")], np.arange(10) % 2 == 0)[0]
    text = paper_report.fall_text(10, EPOCHS, STRICT, np.sqrt(np.mean(np.var(d, -1, ddof=1))))
    fall, spread = fall_of(text)
    held = decided(only(["ant"], simulated(np.random.default_rng(9), grids, sd=0.05, wobble=spread / np.sqrt(2),
                                           fall={"DDPG": fall})), perms=99)[("ant: DDPG's curve falls", "ant")][0]
    assert abs(held.mean() - 0.8) <= both(0.8, grids, 10000), (text, held.mean())


def test_ahead_on_8_of_10_on_exactly_8_tasks_is_held_as_often_as_stated():
    """The cell states what "ahead on 8 of 10" finds on exactly 8 tasks (none on the other 2, the claim at
    its weakest) at Holm's second step (0.05 / 14: "across tasks" is held first on such grids): with
    these tests' 999 permutations nothing reaches 80%, and at 4 sd (P(X > Y) = 0.998) it states the share
    of its simulated grids held (here from 150 grids; the report's: 1,000). 100 grids with that effect,
    decided by the report, hold it as often (+- 3 Monte-Carlo sds of both). The old cell (P >= 0.87 "on at
    least 8 tasks", a planted bug) promised 80% where 1.3% were held; a pooled permutation null (another:
    it ignores each grid's own floor of permutations) stated 80% at P = 0.99, where 10-14% were held."""
    claim, grids, cell_grids = ("PDDPG with its best noise is ahead of DDPG with its best noise on 8 of 10 tasks",
                                "all"), 100, 150
    shift, share = paper_report.detectable_eight(10, paper_report.ALPHA / (paper_report.FAMILY_SIZE - 1), PERMS,
                                                 grids=cell_grids)
    assert not np.isfinite(shift), shift
    level = ("hopper", "ant")  # no effect on these two; DDPG's noises moved down, so that no other claim moves
    held = decided(simulated(np.random.default_rng(10), grids, rho=0.0,
                             effect=lambda t, a, n: -0.3 * 4.0 * (a == "DDPG" and n != "none" and t not in level)),
                   perms=PERMS)[claim][0]
    assert abs(held.mean() - share) <= both(max(share, 0.05), grids, cell_grids), (share, held.mean())


def test_the_equivalence_claims_are_held_at_the_spread_they_state():
    """An equivalence claim states the spread of runs at which it is held 80% of the time with no
    difference at all (4 decimals, from 10,000 draws); grids at that spread hold it on 80% (+- 3
    Monte-Carlo sds of both) of 800."""
    grids = 800
    for claim, task, kind, text in (
            ("PDDPG's gain over DDPG is marginal", "reacher", "runs", paper_report.equivalence_spread("marginal", 10, STRICT)),
            ("noise does not help PDDPG", "inverted_pendulum", "runs", paper_report.equivalence_spread("noise", 10, STRICT)),
            ("ant: PDDPG's curve holds", "ant", "drop", paper_report.equivalence_spread("curve", 10, STRICT, EPOCHS))):
        sd = spread_of(text)
        scores = (simulated(np.random.default_rng(4), grids, sd=sd, rho=0.0) if kind == "runs" else
                  simulated(np.random.default_rng(4), grids, sd=0.05, wobble=sd / np.sqrt(2)))
        held = decided(only([task], scores), perms=99)[(claim, task)][0]
        assert abs(held.mean() - 0.8) <= both(0.8, grids, 10000), (claim, sd, held.mean())


def test_ahead_on_8_of_10_can_be_held_and_not_held():
    """PDDPG 1.5 sd ahead on all ten tasks: held on 19% of 120 grids here (Fisher's combination alone in a
    family of 9 claims: 47%; the first rule: 0-1%); ahead
    on 2 and 1.5 sd behind on 8: not held on 96% (the first rule: unclear on every grid); with no
    effect: neither (ahead on 2 and level on the other 8 stays unclear: no test can tell "level" from
    "slightly ahead")."""
    claim = ("PDDPG with its best noise is ahead of DDPG with its best noise on 8 of 10 tasks", "all")
    grids = 120
    ahead = decided(simulated(np.random.default_rng(4), grids, rho=0.0, effect=lambda t, a, n: 0.45 * (a == "PDDPG")),
                    perms=PERMS)
    assert ahead[claim][0].mean() >= 0.12 and not ahead[claim][1].any()
    behind = decided(simulated(np.random.default_rng(5), grids // 2, rho=0.0,
                               effect=lambda t, a, n: 0.45 * (a == "PDDPG") * (1 if t in ("hopper", "ant") else -1)),
                     perms=PERMS)
    assert behind[claim][1].mean() >= 0.9 and not behind[claim][0].any()


@pytest.mark.parametrize("shape", ["flat", "peaked"])
def test_the_ant_rule_at_the_margin(shape):
    """True falls of exactly the margin (0.1 of the span; spread 0.05 between runs, 0.03 between
    epochs), on flat-topped and on peaked curves: "falls" and "holds" each held on at most 5% of 400
    grids, in the report's family, and each test alone (p below 0.05) on at most 5% (+ 3 Monte-Carlo
    sds). On peaked curves the old rule (the drop from a peak chosen on the other half, a planted bug)
    held "holds" on 8%: a chosen peak misses the true one and the drop comes out low."""
    grids, m = 400, paper_report.MARGIN
    words = decided(only(["ant"], simulated(np.random.default_rng(6), grids, sd=0.05, wobble=0.03,
                                            fall={"DDPG": m, "PDDPG": m}, shape=shape)), perms=99)
    for claim in ("ant: DDPG's curve falls", "ant: PDDPG's curve holds"):
        held, _, p = words[(claim, "ant")]
        assert held.mean() <= 0.05, claim
        assert np.mean(p < 0.05) <= 0.05 + allowance(0.05, grids), claim  # each test alone keeps its level


def test_a_rising_curve_is_decided_not_unclear():
    """Curves that rise to their last epoch (the peak is the end: nothing fell) measured precisely:
    "holds" is held and "falls" not held on nearly every grid. The old rule (a planted bug) called any
    grid whose chosen peak was the last epoch unclear, here most grids."""
    words = decided(only(["ant"], simulated(np.random.default_rng(7), 100, sd=0.05, wobble=0.01,
                                            fall={"DDPG": 0.3, "PDDPG": 0.3}, shape="rising")), perms=99)
    assert words[("ant: PDDPG's curve holds", "ant")][0].mean() >= 0.95
    assert words[("ant: DDPG's curve falls", "ant")][1].mean() >= 0.95


@pytest.mark.parametrize("shape", ["flat", "peaked"])
def test_the_fall_interval_covers_the_true_fall(shape):
    """The printed 95% interval of ant's fall (its low end from the cross-fitted drops, its high end
    every epoch's bound) covers the true fall on at least 95% (- 3 Monte-Carlo sds) of 2,000 grids;
    here 96% on flat and 98% on peaked curves (each end a 97.5% bound, and the maximum over epochs
    can only widen it). The old interval (the cross-fitted drops' t interval, a planted bug) covered
    92% and 90%."""
    grids, m = 2000, paper_report.MARGIN
    scores = simulated(np.random.default_rng(11), grids, sd=0.05, wobble=0.03, fall={"PDDPG": m}, shape=shape)
    curves = scores.curves["ant"][:, paper_report.row("PDDPG", "none")]
    e = paper_report.fall(curves, np.arange(10) % 2 == 0).interval
    truth = true_fall(shape, curves.shape[-1], m)
    assert np.mean((e.low <= truth) & (truth <= e.high)) >= 0.95 - allowance(0.95, grids)


def test_equivalence_claims_at_the_margin_are_held_at_most_5_percent_each_and_together():
    """True differences of exactly the margin on all six equivalence claims at once (PDDPG 0.1 of the
    span above DDPG on reacher, inverted_double_pendulum and walker2d; every noise 0.1 above none on
    inverted_pendulum and inverted_double_pendulum; ant's PDDPG falling by 0.1 from a peak; spread 0.1):
    each is false by a hair, held on at most 5% of 800 grids, and any of them on at most 5% (one Holm
    family with the directional claims). Before, each was decided on its own interval (a planted bug):
    at least one held on 15-18%."""
    grids, m = 800, paper_report.MARGIN
    scores = simulated(np.random.default_rng(8), grids, sd=0.1, rho=0.0, effect=at_the_margins(),
                       fall={"PDDPG": m}, wobble=0.03, shape="peaked")
    words = decided(only(EQUIVALENCE_TASKS, scores), perms=99)
    for key in EQUIVALENCE:
        assert words[key][0].mean() <= 0.05, key
    assert np.mean(np.any([words[key][0] for key in EQUIVALENCE], 0)) <= 0.05


def test_noise_does_not_help_when_one_noise_gains_the_margin():
    """Adaptive noise alone 0.1 of the span above none, the others level: "noise does not help" is
    false, held on at most 5% of 800 grids, and its test alone (p below 0.05) too: every noise's gain
    must be shown below the margin. The cross-fitted best noise's gain (the old rule, a planted bug)
    underestimates the best's and held it on 8-9%."""
    grids = 800
    scores = simulated(np.random.default_rng(12), grids, sd=0.1, rho=0.0, effect=at_the_margins(one_noise=True))
    words = decided(only(["inverted_pendulum"], scores), perms=99)
    held, _, p = words[("noise does not help PDDPG", "inverted_pendulum")]
    assert held.mean() <= 0.05 and np.mean(p < 0.05) <= 0.05 + allowance(0.05, grids)  # alone too

"""experiments/paper_report.py on made-up grids whose answer is known: with no effect at all it must
claim nothing (each directional claim, and the family of them, held on at most 5% of null grids), with a
known effect it must find it at the power its table states, and runs it must not pool it refuses.

Two kinds of grid: run directories' rows (plot.Run), read as the report reads them, and many grids at
once as arrays (paper_report.Scores, simulated in numpy), so that rates are measured on hundreds of
grids in seconds. Rates get a Monte-Carlo allowance of 3 sds, fixed before looking."""
import json
import os
import pathlib
import subprocess
import sys

import numpy as np
import pytest
import yaml
from scipy.stats import norm

from pddpg_jax.plotting import NOISES, PAPER_TASKS, Run, groups

ROOT = pathlib.Path(__file__).parents[1]
sys.path.insert(0, str(ROOT / "experiments"))
import paper_report  # noqa: E402

REPS = 400  # bootstrap replications (IQM) in these tests (the report's default is 2,000)
PERMS = 200  # permutations of a cross-fitted test (the report's 2,000); above 9 / 0.05, so Holm can reach 0.05 / 9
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
    return {(c.claim.split(" (")[0], c.task): c.verdict for c in paper_report.claims(by_group, BOUNDS, perms=PERMS)}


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
    claim = next(c for c in paper_report.claims(by_group, BOUNDS, perms=PERMS)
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


def fake_run_dir(path, env, algo, noise, seed, values, total):
    from pddpg_jax.cli_config import compose
    path.mkdir(parents=True)
    cfg = compose([f"env={env}", "preset=paper", f"algo={algo}", f"noise={noise}", f"seed={seed}",
                   f"train.total_steps={total}"])
    (path / "config.yaml").write_text(yaml.safe_dump(cfg))
    rows = [{"env_steps": 2000 * (i + 1), "reward_history": float(v)} for i, v in enumerate(values)]
    (path / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))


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
    bounds = tmp_path / "bounds.yaml"
    bounds.write_text(yaml.safe_dump({"tasks": {"walker2d": {"random": 0.0, "reference": 1.0}}}))
    proc = report_cli(tmp_path / "hopper", "--bounds", bounds)
    assert proc.returncode == 2 and proc.stderr.startswith("error: no normalisation bounds for task 'hopper'")
    assert len(proc.stderr.splitlines()) == 1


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


# --- many grids at once, as arrays ----------------------------------------------------------------

def simulated(rng, grids, seeds=10, epochs=EPOCHS, sd=0.3, rho=0.3, wobble=None, effect=None, fall=None):
    """Normalised Scores of `grids` grids at once: each run's level 0.5 + effect(task, algo, noise) +
    sd * N(0, 1), a seed's variants correlated by rho (they share a start); ant's curves at the level,
    falling by fall[algo] over the second half, each epoch adding N(0, wobble) (default sd / 3)."""
    variants = paper_report.VARIANTS
    wobble = sd / 3 if wobble is None else wobble
    eff = np.array([[0.0 if effect is None else effect(t, a, n) for a, n in variants] for t in PAPER_TASKS])

    def draw():
        shared = rng.normal(size=(grids, len(PAPER_TASKS), 1, seeds))
        own = rng.normal(size=(grids, len(PAPER_TASKS), len(variants), seeds))
        return 0.5 + eff[None, :, :, None] + sd * (np.sqrt(rho) * shared + np.sqrt(1 - rho) * own)

    final, speed = draw(), draw()
    t = np.arange(1, epochs + 1) / epochs
    f = np.array([(fall or {}).get(a, 0.0) for a, _ in variants])
    curves = (final[:, PAPER_TASKS.index("ant"), :, :, None] - f[None, :, None, None] * np.clip(2 * t - 1, 0, 1)
              + rng.normal(0, wobble, (grids, len(variants), seeds, epochs)))
    every = {k: np.arange(seeds) for k in PAPER_TASKS}
    return paper_report.Scores({k: final[:, i] for i, k in enumerate(PAPER_TASKS)},
                               {k: speed[:, i] for i, k in enumerate(PAPER_TASKS)}, {"ant": curves}, every,
                               {"ant": np.arange(1.0, epochs + 1)})


def decided(scores, seed=0, perms=PERMS):
    """{(claim, task): (held, not held, raw p_held)} over the grids."""
    decisions = paper_report.claim_decisions(scores, np.random.default_rng(seed), perms=perms)
    words, _, _ = paper_report.decide(decisions)
    return {(d.claim.split(" (")[0], d.task): (w == 1, w == -1, np.asarray(d.p_held)) for d, w in zip(decisions, words)}


def allowance(rate, grids):
    return 3 * np.sqrt(rate * (1 - rate) / grids)


def test_null_grids_hold_no_directional_claim_and_the_family_at_most_5_percent():
    """400 grids without any effect (spread 0.3 of the span, a seed's variants correlated 0.3): each
    directional claim, and any of the 9 (Holm), is held on at most 5%. Here any one is held on 1-3%;
    without Holm (a planted bug) on about 20%; the old report held one on 6-8%."""
    grids = 400
    words = decided(simulated(np.random.default_rng(0), grids))
    directional = {k: v for k, v in words.items() if k[0] in FAMILY}
    assert len(directional) == 9
    for key, (held, _, _) in directional.items():
        assert held.mean() <= 0.05, key
    assert np.mean(np.any([held for held, _, _ in directional.values()], 0)) <= 0.05


FAMILY = ("PDDPG learns faster than DDPG", "ant: DDPG's curve falls", "noise helps PDDPG",
          "PDDPG with its best noise is ahead of DDPG with its best noise on 8 of 10 tasks",
          "PDDPG with its best noise beats DDPG with its best noise, across tasks")


def only(tasks, scores):
    """scores restricted to some tasks (the claims on other tasks read "too few runs")."""
    return scores._replace(final={t: scores.final[t] for t in tasks}, speed={t: scores.speed[t] for t in tasks},
                           seeds={t: scores.seeds[t] for t in tasks},
                           curves={t: c for t, c in scores.curves.items() if t in tasks})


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


def test_known_effects_are_found_at_the_stated_power():
    """Each claim's table entry says what it finds 80% of the time; grids with exactly that effect
    (and none elsewhere, so Holm's first step applies) find it on at least 80% (- 3 Monte-Carlo sds);
    likewise an equivalence claim at the spread of runs it states, with no difference.
    Selecting on even seeds and testing on odd (a planted bug: half the runs tested) finds nothing up to
    3 sd at Holm's first step for "noise helps" (5 v 5 runs after choosing among 3 noises)."""
    grids = 300
    for task, claim, effect in (
            ("halfcheetah", "PDDPG learns faster than DDPG",
             lambda p: lambda t, a, n: p * (t == "halfcheetah" and a == "PDDPG")),
            ("walker2d", "noise helps PDDPG",
             lambda p: lambda t, a, n: p * (t == "walker2d" and a == "PDDPG" and n != "none"))):
        stated = next(d for d in paper_report.claim_decisions(simulated(np.random.default_rng(2), 2), perms=PERMS)
                      if d.claim.startswith(claim) and d.task == task).detectable
        assert "nothing" not in stated, (claim, stated)  # a claim whose test can find no effect up to 3 sd
        p = float(stated.split(">= ")[1].split()[0].rstrip(","))
        shift = 0.3 * np.sqrt(2) * norm.ppf(p)  # in the span's units: sd 0.3
        held = decided(simulated(np.random.default_rng(3), grids, rho=0.0, effect=effect(shift)))[(claim, task)][0]
        assert held.mean() >= 0.8 - allowance(0.8, grids), (claim, stated, held.mean())
    # The equivalence claims state the spread of runs at which they are held 80% of the time with no difference.
    stated = next(d for d in paper_report.claim_decisions(simulated(np.random.default_rng(2), 2), perms=PERMS)
                  if d.claim.startswith("PDDPG's gain over DDPG is marginal") and d.task == "reacher").detectable
    sd = float(stated.split("<= ")[1].split()[0])
    held = decided(only(["reacher"], simulated(np.random.default_rng(4), grids, sd=sd, rho=0.0)))[
        ("PDDPG's gain over DDPG is marginal", "reacher")][0]
    assert held.mean() >= 0.8 - allowance(0.8, grids), (stated, held.mean())


def test_ahead_on_8_of_10_can_be_held_and_not_held():
    """PDDPG 1.5 sd ahead on all ten tasks: held on 47% of grids here (the old rule: 0-1%); ahead on 2 and
    1.5 sd behind on 8: not held on 96% (the old rule: unclear on every grid); with no effect: neither
    (ahead on 2 and level on the other 8 stays unclear: no test can tell "level" from "slightly ahead")."""
    claim = ("PDDPG with its best noise is ahead of DDPG with its best noise on 8 of 10 tasks", "all")
    grids = 200
    ahead = decided(simulated(np.random.default_rng(4), grids, rho=0.0, effect=lambda t, a, n: 0.45 * (a == "PDDPG")))
    assert ahead[claim][0].mean() >= 0.35 and not ahead[claim][1].any()
    behind = decided(simulated(np.random.default_rng(5), grids, rho=0.0,
                               effect=lambda t, a, n: 0.45 * (a == "PDDPG") * (1 if t in ("hopper", "ant") else -1)))
    assert behind[claim][1].mean() >= 0.9 and not behind[claim][0].any()


def test_the_ant_rule_at_the_margin_and_without_information():
    """True falls of exactly the margin (0.1 of the span; spread 0.05 between runs, 0.03 between
    epochs): "falls" and "holds" each held on at most 5% of 400 grids. And a grid whose even seeds peak
    at the last epoch: half the drops are 0 by construction; that is no information, so "holds" is
    unclear (without the rule, a planted bug, it is held)."""
    grids = 400
    words = decided(simulated(np.random.default_rng(6), grids, sd=0.05, wobble=0.03,
                              fall={"DDPG": paper_report.MARGIN, "PDDPG": paper_report.MARGIN}))
    assert words[("ant: DDPG's curve falls", "ant")][0].mean() <= 0.05
    assert words[("ant: PDDPG's curve holds", "ant")][0].mean() <= 0.05
    scores = simulated(np.random.default_rng(7), 1, sd=0.05, wobble=0.001)
    curves = scores.curves["ant"].copy()
    pddpg = paper_report.row("PDDPG", "none")
    curves[0, pddpg, 0::2, -1] += 0.05  # the even seeds' mean curve peaks at the end
    curves[0, pddpg, 1::2, 5] += 0.05   # the odd seeds' at epoch 6, 0.05 above their end: within the margin
    words = decided(scores._replace(curves={"ant": curves[0]}, final={t: v[0] for t, v in scores.final.items()},
                                    speed={t: v[0] for t, v in scores.speed.items()}))
    assert not words[("ant: PDDPG's curve holds", "ant")][0] and not words[("ant: PDDPG's curve holds", "ant")][1]


def test_equivalence_claims_at_the_margin_are_held_at_most_5_percent():
    """True differences of exactly the margin (PDDPG 0.1 of the span above DDPG on reacher,
    inverted_double_pendulum and walker2d; every noise 0.1 above none on inverted_pendulum and
    inverted_double_pendulum; spread 0.1): "marginal" and "noise does not help" are false by a hair and
    held on at most 5% of 800 grids (2.5% for an exact 95% interval; on 2,000 grids 1.7% and, cross-fitted,
    2.8-3.5%). Judged by the point estimate alone (a planted bug), they are held on about half."""
    margin, grids = paper_report.MARGIN, 800

    def effect(t, a, n):
        return margin * (a == "PDDPG") * ((t in ("reacher", "inverted_double_pendulum", "walker2d"))
                                          + (n != "none" and t in ("inverted_pendulum", "inverted_double_pendulum")))
    tasks = ["reacher", "inverted_double_pendulum", "walker2d", "inverted_pendulum"]
    words = decided(only(tasks, simulated(np.random.default_rng(8), grids, sd=0.1, rho=0.0, effect=effect)))
    for task in ("reacher", "inverted_double_pendulum", "walker2d"):
        assert words[("PDDPG's gain over DDPG is marginal", task)][0].mean() <= 0.05, task
    for task in ("inverted_pendulum", "inverted_double_pendulum"):
        assert words[("noise does not help PDDPG", task)][0].mean() <= 0.05, task

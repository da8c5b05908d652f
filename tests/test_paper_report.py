"""experiments/paper_report.py on made-up grids whose answer is known: with no effect at all it must
claim nothing, with a known effect it must find it, and its intervals must cover the truth."""
import json
import pathlib
import subprocess
import sys

import numpy as np
import pytest
import yaml

from pddpg_jax.plot import NOISES, PAPER_TASKS, Run, groups

ROOT = pathlib.Path(__file__).parents[1]
sys.path.insert(0, str(ROOT / "experiments"))
import paper_report  # noqa: E402

REPS = 400  # bootstrap replications in these tests (the report's default is 2,000)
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
    return {(c.claim.split(" (")[0], c.task): c.verdict for c in paper_report.claims(by_group, BOUNDS, reps=REPS)}


def test_grids_with_no_effect_claim_nothing():
    """Noisy null grids (spread 0.3 of the span between runs and between epochs): no claim, neither one that a difference exists nor
    one that none does ("marginal", "does not help", "holds"), may come out held on more than 2 of 20
    grids: the data cannot tell, so the verdict is unclear (the old report had "marginal" and "does
    not help" held on 18 of 20 such grids, counting unclear as held)."""
    rng = np.random.default_rng(0)
    held, words = {}, []
    for _ in range(20):
        for key, word in verdicts(grid(rng, sd=300, wobble=300)).items():
            held.setdefault(key[0], []).append(word == "held")
            words.append((key, word))
    rates = {claim: np.mean(h) for claim, h in held.items()}
    assert max(rates.values()) <= 0.1, rates
    # Coverage: a directional claim is unclear exactly when the interval of P(X > Y) holds the truth, 0.5.
    directional = [w for (c, _), w in words if c in ("PDDPG learns faster than DDPG", "noise helps PDDPG")]
    assert np.mean([w == "unclear" for w in directional]) >= 0.9
    assert rates["PDDPG with its best noise is ahead of DDPG with its best noise on 8 of 10 tasks"] == 0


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
    """gaussian looks best on the even (selection) seeds and is bad on the odd (test) ones, where ou
    is best: choosing on the test seeds would find a gain that the choice does not have."""
    def effect(task, algo, noise, seed):
        even = seed % 2 == 0
        return {"none": 0.0, "gaussian": 100.0 if even else -300.0, "ou": 0.0 if even else 200.0}.get(noise, -400.0)
    by_group = grid(np.random.default_rng(3), sd=10, effect=effect)
    assert paper_report.best_noise(by_group, "walker2d") == "gaussian"
    claim = next(c for c in paper_report.claims(by_group, BOUNDS, reps=REPS)
                 if c.claim.startswith("noise helps") and c.task == "walker2d")
    assert claim.verdict == "not held" and "gaussian" in claim.claim, claim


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


def test_the_report_reads_run_directories_and_leaves_out_the_toy_env(tmp_path):
    """From files: a finished and an unfinished hopper run, a `fast` run; the report names what it
    left out, and a missing bound is one line and exit 2."""
    fake_run_dir(tmp_path / "hopper/pddpg-none/seed0", "hopper", "pddpg", "none", 0, [10, 20, 30], 6000)
    fake_run_dir(tmp_path / "hopper/pddpg-none/seed1", "hopper", "pddpg", "none", 1, [10, 20], 6000)
    fake_run_dir(tmp_path / "fast/pddpg-none/seed0", "fast", "pddpg", "none", 0, [1, 2, 3], 6000)
    report = "\n".join(paper_report.report([str(tmp_path)], BOUNDS, out=None, reps=REPS))
    assert "1 of 10 tasks with finished runs: hopper" in report
    assert "Not among the paper's ten tasks, left out: fast." in report
    assert "| hopper | PDDPG | none | 1 | 4,000 | 6,000 |" in report
    bounds = tmp_path / "bounds.yaml"
    bounds.write_text(yaml.safe_dump({"tasks": {"walker2d": {"random": 0.0, "reference": 1.0}}}))
    proc = subprocess.run([sys.executable, str(ROOT / "experiments" / "paper_report.py"), str(tmp_path / "hopper"),
                           "--bounds", str(bounds)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr  # one finished run per side: nothing to normalise yet
    fake_run_dir(tmp_path / "hopper/ddpg-none/seed0", "hopper", "ddpg", "none", 0, [1, 2, 3], 6000)
    fake_run_dir(tmp_path / "hopper/ddpg-none/seed2", "hopper", "ddpg", "none", 2, [1, 2, 3], 6000)
    fake_run_dir(tmp_path / "hopper/pddpg-none/seed2", "hopper", "pddpg", "none", 2, [10, 20, 30], 6000)
    proc = subprocess.run([sys.executable, str(ROOT / "experiments" / "paper_report.py"), str(tmp_path / "hopper"),
                           "--bounds", str(bounds)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2 and proc.stderr.startswith("error: no normalisation bounds for task 'hopper'")
    assert len(proc.stderr.splitlines()) == 1


def test_the_committed_bounds_cover_the_ten_tasks():
    bounds = paper_report.load_bounds()
    assert sorted(bounds) == sorted(PAPER_TASKS), "experiments/results/paper/bounds.yaml lacks tasks"
    assert all(reference > random for random, reference in bounds.values())

"""experiments/laptop_report.py: the laptop study's claims from run directories, and their level."""
import json
import os
import sys

import numpy as np
import yaml

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "experiments"))

import laptop_report  # noqa: E402

MOUNTAIN_CAR = "gymnax/MountainCarContinuous-v0"


def fake_run(path, algo, noise, seed, score, total=4000):
    from pddpg_jax.cli_config import compose
    path.mkdir(parents=True)
    cfg = compose([f"env={MOUNTAIN_CAR}", f"algo={algo}", f"noise={noise}", f"seed={seed}", f"train.total_steps={total}"])
    (path / "config.yaml").write_text(yaml.safe_dump(cfg))
    rows = [{"env_steps": 2000, "eval_return": -5.0}, {"env_steps": total, "eval_return": float(score)}]
    (path / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))


def test_parameter_noise_that_solves_where_action_noise_fails_is_held_and_per_stays_unclear(tmp_path):
    jitter = np.random.default_rng(0).normal(size=(4, 8))  # the same for DDPG and PDDPG: PER changes nothing
    for algo in ("ddpg", "pddpg"):
        for i, (noise, level) in enumerate((("none", -1.0), ("gaussian", -1.0), ("ou", -1.0), ("adaptive", 93.0))):
            for seed in range(8):
                fake_run(tmp_path / f"{algo}-{noise}/seed{seed}", algo, noise, seed, level + jitter[i, seed])
    text = "\n".join(laptop_report.report([str(tmp_path)]))
    for algo in ("DDPG", "PDDPG"):
        for other in ("gaussian", "ou"):
            assert f"| {MOUNTAIN_CAR}, {algo}: parameter noise beats {other} | held |" in text
        assert f"| {algo} | adaptive | 8 | 8 of 8 |" in text and f"| {algo} | gaussian | 8 | 0 of 8 |" in text
    for noise in ("none", "gaussian", "ou", "adaptive"):
        assert f"| {MOUNTAIN_CAR}, {noise}: PER changes the score | unclear |" in text


def test_parameter_noise_that_does_worse_is_not_held():
    scores = {(algo, noise): np.arange(8.0) + (0.0 if noise == "adaptive" else 50.0)
              for algo in laptop_report.ALGOS for noise in ("none", "gaussian", "ou", "adaptive")}
    verdicts = dict((name, v) for name, v, _ in laptop_report.verdicts(laptop_report.claims_of("t", scores)))
    assert verdicts["t, DDPG: parameter noise beats gaussian"] == "not held"
    assert verdicts["t, PDDPG: parameter noise beats ou"] == "not held"
    scores[("PDDPG", "none")] = scores[("PDDPG", "none")] + 100.0  # PER far better without noise
    verdicts = dict((name, v) for name, v, _ in laptop_report.verdicts(laptop_report.claims_of("t", scores)))
    assert verdicts["t, none: PER changes the score"] == "held"


def test_on_null_grids_the_family_holds_a_claim_at_most_five_percent_of_the_time():
    """400 grids of two tasks where no variant differs: Holm keeps the chance that any of the 16
    claims is held at or below 5% (Monte-Carlo sd ~1.1 points; Holm is conservative here)."""
    rng = np.random.default_rng(1)
    held = 0
    for _ in range(400):
        claims = []
        for task in ("a", "b"):
            scores = {(a, n): rng.normal(size=10) for a in laptop_report.ALGOS for n in ("none", "gaussian", "ou", "adaptive")}
            claims += laptop_report.claims_of(task, scores)
        held += any(v != "unclear" for _, v, _ in laptop_report.verdicts(claims))
    assert held / 400 <= 0.05


def test_a_missing_directory_is_one_line_exit_2_and_nothing_written(tmp_path, capsys):
    out = tmp_path / "claims.md"
    assert laptop_report.main([str(tmp_path / "nonexistent_dir"), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"error: '{tmp_path / 'nonexistent_dir'}' is not a directory"), err
    assert not out.exists()


def test_a_run_without_eval_rows_is_listed_as_dropped(tmp_path):
    """A finished run that never evaluated, and one whose last evaluation is NaN (diverged): listed with
    why beside "Missing runs: none" (the old report dropped both silently), and the table's score is the
    median of the rest with its order-statistic interval."""
    for seed in range(6):
        fake_run(tmp_path / f"pddpg-adaptive/seed{seed}", "pddpg", "adaptive", seed, 90.0 + seed)
    fake_run(tmp_path / "pddpg-adaptive/seed6", "pddpg", "adaptive", 6, 0.0)
    (tmp_path / "pddpg-adaptive/seed6/metrics.jsonl").write_text(
        json.dumps({"env_steps": 2000}) + "\n" + json.dumps({"env_steps": 4000}) + "\n")
    fake_run(tmp_path / "pddpg-adaptive/seed7", "pddpg", "adaptive", 7, float("nan"))
    text = "\n".join(laptop_report.report([str(tmp_path)]))
    assert "Missing runs: none" in text and "Dropped runs: 2 finished but without a score" in text
    assert "| 6 | no eval_return rows |" in text and "| 7 | diverged: eval_return NaN from env step 4,000 on |" in text
    assert "| PDDPG | adaptive | 6 | 6 of 6 | 92.5 [90.4, 94.6] |" in text  # 6 runs: the median, interpolated

"""experiments/paper_report.py on made-up runs whose answer is known."""
import json
import pathlib
import sys

import numpy as np
import yaml

from pddpg_jax.cli_config import compose

sys.path.insert(0, str(pathlib.Path(__file__).parents[1] / "experiments"))
import paper_report  # noqa: E402


def fake_run(path, env, algo, noise, curve):
    path.mkdir(parents=True)
    (path / "config.yaml").write_text(yaml.safe_dump(compose([f"env={env}", "preset=paper", f"algo={algo}",
                                                              f"noise={noise}"])))
    rows = [{"env_steps": 2000 * (i + 1), "reward_history": float(v)} for i, v in enumerate(curve)]
    (path / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))


def test_claims_come_out_as_the_runs_say(tmp_path):
    rng = np.random.default_rng(0)
    rise = np.linspace(0, 1, 20)
    for seed in range(5):
        # hopper: PDDPG clearly faster and better; walker2d: DDPG clearly better; ant: nothing.
        fake_run(tmp_path / f"hopper/p/{seed}", "hopper", "pddpg", "none", 1000 * rise + rng.normal(0, 10, 20))
        fake_run(tmp_path / f"hopper/d/{seed}", "hopper", "ddpg", "none", 300 * rise + rng.normal(0, 10, 20))
        fake_run(tmp_path / f"walker2d/p/{seed}", "walker2d", "pddpg", "none", 100 * rise + rng.normal(0, 10, 20))
        fake_run(tmp_path / f"walker2d/d/{seed}", "walker2d", "ddpg", "none", 900 * rise + rng.normal(0, 10, 20))
    by_group = paper_report.groups(paper_report.find_runs([str(tmp_path)]))
    rows = {tuple(cell.strip() for cell in line.split("|")[1:4]) for line in paper_report.claims(by_group)[2:]}
    faster = "PDDPG learns faster than DDPG (no noise; mean reward history over epochs)"
    assert (faster, "hopper", "held") in rows
    assert (faster, "ant", "unclear") in rows and (faster, "halfcheetah", "unclear") in rows
    marginal = "PDDPG's gain over DDPG is marginal (no clear difference either way)"
    assert (marginal, "walker2d", "not held (a loss)") in rows
    aggregate = "\n".join(paper_report.aggregate(by_group))
    assert "| PDDPG none | 2 |" in aggregate and "| DDPG none | 2 |" in aggregate

"""experiments/bench_noise.py reports both methods for every size, and only when they agree."""
import pathlib
import sys

import jax.numpy as jnp
import pytest

sys.path.insert(0, str(pathlib.Path(__file__).parents[1] / "experiments"))
import bench_noise  # noqa: E402


def test_bench_noise_writes_a_row_per_size_and_start_count(tmp_path):
    out = tmp_path / "noise.md"
    bench_noise.main(["--num-envs", "16", "--starts", "0", "1", "8", "--seeds", "1", "2", "--steps", "2",
                      "--repeats", "1", "--out", str(out)])
    rows = [[cell.strip() for cell in line.split("|")[1:-1]] for line in out.read_text().splitlines()
            if line.startswith("| 16 |")]
    assert [(row[1], row[2]) for row in rows] == [(s, n) for s in ("1", "2") for n in ("0", "1", "8")]
    assert all(float(row[3]) > 0 and float(row[4]) > 0 for row in rows)


def test_bench_noise_refuses_to_time_a_method_that_draws_other_perturbations(tmp_path, monkeypatch):
    def resamples_one_env_too_many(key, perturbation, params, done):
        return bench_noise.noise.resample_where(key, perturbation, params, jnp.maximum(done, done[::-1]))
    monkeypatch.setitem(bench_noise.METHODS, "now", resamples_one_env_too_many)
    with pytest.raises(AssertionError, match="before and now give different perturbations"):
        bench_noise.main(["--num-envs", "16", "--starts", "1", "--seeds", "1", "--steps", "2", "--repeats", "1",
                          "--out", str(tmp_path / "noise.md")])

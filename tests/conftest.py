"""Test-session set-up: CPU only, and a persistent compilation cache so that the programs the
CLI subprocesses compile again (same shapes, same code) load instead of recompiling."""
import os
import pathlib

os.environ.setdefault("JAX_PLATFORMS", "cpu")
_cache = pathlib.Path(__file__).resolve().parent.parent / ".jax_cache"
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", str(_cache))
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "1")

import jax  # noqa: E402

jax.config.update("jax_compilation_cache_dir", os.environ["JAX_COMPILATION_CACHE_DIR"])
jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)


# The files that take longest, longest first (their tests' total, cold, 2-core CPU, --durations, 2026-12-22:
# test_cli 260 s down to test_readme 44 s).
# Under `-n 2 --dist loadfile` a worker takes the next file when it finishes one, in collection order; run
# alphabetically, test_train and test_variants (156 s and 104 s) come last, and a worker that finishes first
# idles while the other runs them. The rest keep their order after these.
LONGEST_FIRST = ("test_cli.py", "test_train.py", "test_fused.py", "test_learning.py", "test_envs.py", "test_render.py",
                 "test_bad_inputs.py", "test_variants.py", "test_paper.py", "test_exploration_in_training.py",
                 "test_noise.py", "test_stops.py", "test_sharding.py", "test_solver_check.py",
                 "test_baselines_options.py", "test_grid_hlo.py", "test_readme.py")


def pytest_collection_modifyitems(items):
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: a file's tests keep their order

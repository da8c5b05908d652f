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

# PDDPG_TEST_COMPILE_LOG=<file>: each test's seconds of tracing, lowering and XLA compiling in the pytest process (not
# in the CLI subprocesses it starts), one JSON line a test, so that a slow test's compile share can be read
# (experiments/suite_compile.py sums them).
if os.environ.get("PDDPG_TEST_COMPILE_LOG"):
    import json

    from jax import monitoring

    _spent: dict = {}
    monitoring.register_event_duration_secs_listener(
        lambda event, seconds, **_: _spent.__setitem__(event, _spent.get(event, 0.0) + seconds))

    def pytest_runtest_logreport(report):
        if report.when == "teardown" and _spent:  # (xdist's controller gets every report too: its _spent is empty)
            with open(os.environ["PDDPG_TEST_COMPILE_LOG"], "a") as f:
                f.write(json.dumps({"test": report.nodeid, **{k.rsplit("/", 1)[-1]: v for k, v in _spent.items()}}) + "\n")
            _spent.clear()

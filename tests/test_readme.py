"""The README's Python code blocks run as written, in order, at a tiny size: `pddpg_jax.Config` is
swapped for one that trains Brax's physics-free `fast` env for a few hundred steps."""
import pathlib
import re

import numpy as np
import pytest

import pddpg_jax
from helpers import small_config

README = pathlib.Path(__file__).resolve().parents[1] / "README.md"


def python_blocks():
    return re.findall(r"```python\n(.*?)```", README.read_text(), re.S)


def tiny_config(env="ant", noise="adaptive", **sections):
    """Whatever the README asks for, the same kind of run at a tiny size."""
    return small_config(noise if isinstance(noise, str) else noise.kind, total_steps=320)


def test_the_readme_shows_the_library_tour():
    assert len(python_blocks()) == 3


def test_every_python_block_of_the_readme_runs_as_written(monkeypatch, capsys):
    monkeypatch.setattr(pddpg_jax, "Config", tiny_config)
    namespace = {}
    tour, chunked, buffer = python_blocks()
    exec(compile(tour, "README.md (library tour)", "exec"), namespace)
    assert np.asarray(namespace["metrics"]["eval_return"]).shape == (2, 2)  # 2 vmapped runs, 2 chunks
    np.testing.assert_allclose(namespace["states"].hparams.alpha, [0.6, 0.0])
    exec(compile(chunked, "README.md (chunked loop)", "exec"), namespace)
    printed = capsys.readouterr().out.splitlines()
    assert len(printed) == 1 and printed[0].startswith("320 ")  # evaluated after the last chunk
    exec(compile(buffer, "README.md (replay buffer)", "exec"), namespace)
    assert int(namespace["state"].size) == 8 and namespace["batch"]["obs"].shape == (4, 3)
    assert float(namespace["weights"].max()) == pytest.approx(1.0)


def test_ci_runs_the_readmes_install_and_test_command():
    # CI must install and test exactly as the README's set-up says (CI's pip is only quieter).
    setup = re.search(r"# 2\. install and run the test suite.*?\n(python3 -m venv [^\n]*)\n", README.read_text(), re.S)
    ci = (README.parent / ".ci" / "run").read_text()
    assert setup and setup.group(1).replace("pip install -e", "pip install -q -e") in ci.splitlines()


def test_the_tours_small_config_is_valid_and_small():
    line = next(l for l in python_blocks()[0].splitlines() if l.startswith("# cfg = pj.Config("))
    cfg = eval(line[len("# cfg = "):], {"pj": pddpg_jax})
    assert cfg.num_chunks * cfg.train.num_envs * cfg.train.iterations_per_chunk <= 20_000


def test_importing_the_replay_buffers_needs_jax_and_flax_only():
    import subprocess
    import sys
    code = "import sys, pddpg_jax.replay; print(sorted(m for m in ('brax', 'mujoco', 'flax') if m in sys.modules))"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                          cwd=README.parent)
    assert proc.stdout.strip() == "['flax']", proc.stderr

"""Every entry point behaves like `python -m pddpg_jax.run`: --help works, and a bad input (the
environment's MUJOCO_GL, an unknown option, and for the commands a run directory that does not exist)
is one line and exit 2, never a traceback.

Each check runs every entry point in one subprocess, one after the other (runpy, as `python -m` and
`python script.py` run them), so that the imports are paid once: seconds, not minutes."""
import json
import os
import pathlib
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
COMMANDS = ["pddpg_jax.run", "pddpg_jax.evaluate", "pddpg_jax.render", "pddpg_jax.plot"]
# Every experiments/ script that runs as a program (the others are modules that the scripts import).
SCRIPTS = sorted(str(p) for p in (ROOT / "experiments").glob("*.py") if 'if __name__ == "__main__"' in p.read_text())

# Runs each entry point of argv[1] (JSON: {entry point: its own arguments}) with its own arguments and then
# argv[2:]; prints, per entry point, [exit code or the exception that escaped, stdout, stderr] as JSON.
DRIVER = r"""
import contextlib, io, json, os, runpy, sys
entries, args, results = json.loads(sys.argv[1]), sys.argv[2:], {}
sys.path.insert(0, os.path.join(os.getcwd(), "experiments"))  # the scripts import their neighbours
for entry, own in entries.items():
    sys.modules.pop("pddpg_jax.guard", None)  # each entry point's own import of it checks again
    out, err, code = io.StringIO(), io.StringIO(), 0
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        sys.argv = [entry, *own, *args]
        try:
            if entry.endswith(".py"):
                runpy.run_path(entry, run_name="__main__")
            else:
                runpy.run_module(entry, run_name="__main__", alter_sys=True)
        except SystemExit as e:
            code = e.code
        except BaseException as e:
            code = f"{type(e).__name__}: {e}"
    results[entry] = [code, out.getvalue(), err.getvalue()]
sys.__stdout__.write(json.dumps(results))
"""


def run_all(entries, *args, **env) -> dict:
    """entries: entry points (a list), or {entry point: the arguments it gets before args}."""
    entries = entries if isinstance(entries, dict) else dict.fromkeys(entries, [])
    path = os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep)  # this checkout's package
    proc = subprocess.run([sys.executable, "-c", DRIVER, json.dumps(entries), *args], capture_output=True, text=True,
                          cwd=ROOT, timeout=600, env={**os.environ, "PYTHONPATH": path, **env})
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.splitlines()[-1] if proc.stdout else "{}")


@pytest.fixture(scope="module")
def help_results():
    return run_all(COMMANDS + SCRIPTS, "--help")


def test_every_script_is_found():
    assert len(SCRIPTS) >= 14 and str(ROOT / "experiments" / "sweep.py") in SCRIPTS


@pytest.mark.parametrize("entry", COMMANDS + SCRIPTS, ids=lambda e: pathlib.Path(e).name)
def test_help_works(help_results, entry):
    code, out, err = help_results[entry]
    assert code in (0, None) and "usage" in out.lower() and "Traceback" not in err, (code, err)


def test_an_unknown_mujoco_gl_is_one_line_and_exit_2_at_every_entry_point():
    results = run_all(COMMANDS + SCRIPTS, "--help", MUJOCO_GL="bogus")
    line = "error: invalid value for environment variable MUJOCO_GL: bogus (unset it, or set egl, osmesa or glfw)\n"
    wrong = {pathlib.Path(e).name: r for e, r in results.items() if r != [2, "", line]}
    assert not wrong and len(results) == len(COMMANDS + SCRIPTS), wrong


def test_a_command_given_a_missing_run_directory_says_so_in_one_line(tmp_path):
    d = str(tmp_path / "missing")
    results = run_all(COMMANDS[1:], d)
    results.update(run_all(COMMANDS[:1], f"resume={d}"))
    assert results == {"pddpg_jax.run": [2, "", f"error: resume={d!r} is not a run directory (no config.yaml)\n"],
                       "pddpg_jax.evaluate": [2, "", f"error: {d!r} is not a run directory (no config.yaml)\n"],
                       "pddpg_jax.render": [2, "", f"error: {d!r} is not a run directory (no config.yaml)\n"],
                       "pddpg_jax.plot": [2, "", f"error: {d!r} is not a directory\n"]}


def test_the_library_never_imports_a_command():
    shims = {"run", "render", "evaluate", "plot"}  # thin `python -m` entry points: each imports its command
    library = sorted(f"pddpg_jax.{p.stem}" for p in (ROOT / "pddpg_jax").glob("*.py") if p.stem not in shims)
    code = ("import importlib, json, sys\n"
            f"for name in {library!r}:\n"
            "    try:\n        importlib.import_module(name)\n"
            "    except ImportError as e:\n        assert 'pddpg_jax' not in str(e), e  # an optional extra (rliable)\n"
            "print(json.dumps(sorted(m for m in sys.modules if m.startswith('pddpg_jax.commands')\n"
            f"                        or m in {tuple(f'pddpg_jax.{s}' for s in sorted(shims))!r})))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert proc.returncode == 0 and len(library) >= 20, proc.stderr
    assert json.loads(proc.stdout.splitlines()[-1]) == []


# What an entry point needs besides options (a required argument), so that the bad option is all that is wrong.
NEEDS = {"pddpg_jax.evaluate": ["some_run_dir"], "pddpg_jax.render": ["some_run_dir"], "pddpg_jax.plot": ["some_run_dir"],
         "bench_peers.py": ["--out", "x"], "paper.py": ["--out", "x"], "paper_report.py": ["x"], "paper_unpack.py": ["x"],
         "laptop_report.py": ["x"], "dmc_report.py": ["x"], "suite_compile.py": ["x"]}


def test_a_bad_option_is_one_line_and_exit_2_at_every_entry_point():
    # `python -m pddpg_jax.run` takes key=value overrides, not options: tests/test_cli.py has its bad input
    entries = {e: NEEDS.get(pathlib.Path(e).name, NEEDS.get(e, [])) for e in COMMANDS[1:] + SCRIPTS}
    results = run_all(entries, "--no-such-option")
    for entry in entries:
        prog = f"python {entry}" if entry.endswith(".py") else f"python -m {entry}"
        assert results[entry] == [2, "", f"error: unrecognized arguments: --no-such-option; see {prog} --help\n"], \
            (entry, results[entry])

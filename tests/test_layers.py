"""The arrows run one way: entry point -> command -> library. Experiments use the installed library, never a
command's internals or a sys.path of their own; the library's run directories need no command-line parser."""
import pathlib
import re
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_no_experiment_imports_a_command_or_edits_sys_path():
    offenders = []
    for path in sorted((ROOT / "experiments").glob("*.py")):
        text = path.read_text()
        if re.search(r"^\s*(from pddpg_jax\.commands|from pddpg_jax import commands|import pddpg_jax\.commands)",
                     text, re.M) or re.search(r"sys\.path\.(insert|append)", text):
            offenders.append(path.name)
    assert offenders == []


def test_no_library_module_imports_a_command():
    offenders = [str(p.relative_to(ROOT)) for p in sorted((ROOT / "pddpg_jax").rglob("*.py"))
                 if "commands" not in p.parts and p.parent.name == "pddpg_jax" and p.name not in (
                     "run.py", "render.py", "evaluate.py", "plot.py")  # the thin `python -m` entry points
                 and re.search(r"^\s*(from pddpg_jax\.commands|from pddpg_jax import commands)", p.read_text(), re.M)]
    assert offenders == []


def test_run_directories_plots_and_the_run_loop_need_no_command_line_parser():
    code = ("import sys, pddpg_jax.rundir, pddpg_jax.plotting, pddpg_jax.runner; "
            "print(sorted(m for m in ('pddpg_jax.cli_config', 'hydra') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.strip() == "[]"

"""What every entry point checks first: `python -m pddpg_jax.<command>` and every experiments/ script
import this module before anything else, and importing it checks the environment. A bad one is one
line naming the value and the valid choices, exit 2, instead of the traceback it would become where
a later import meets it.

    import pddpg_jax.guard  # noqa: F401  first: a bad environment is one line, not a traceback
"""
from __future__ import annotations

import argparse
import os
import sys

MUJOCO_GL_CHOICES = "unset it, or set egl, osmesa or glfw"


def mujoco_gl_problem() -> str | None:
    """MuJoCo's refusal of the MUJOCO_GL it is given (it raises when imported with a value it does not
    know), or None. Other import failures are left to the command that renders (render explains them)."""
    if not os.environ.get("MUJOCO_GL"):
        return None
    try:
        import mujoco  # noqa: F401  Brax imports it too: whatever runs MuJoCo meets this first
    except RuntimeError as e:
        if "MUJOCO_GL" in str(e):
            return f"{e} ({MUJOCO_GL_CHOICES})"
        return None
    except Exception:
        return None
    return None


class ArgumentParser(argparse.ArgumentParser):
    """argparse's parser with its errors in one line, as every other bad input (argparse prints the usage
    and the error on two): the commands' and the experiments/ scripts' options. A script's usage and errors
    name it as it was run (`python experiments/sweep.py`), where argparse would keep its file name alone."""

    def __init__(self, *args, prog: str | None = None, **kwargs):
        super().__init__(*args, prog=prog or f"python {sys.argv[0]}", **kwargs)

    def error(self, message: str):
        self.exit(2, f"error: {message}; see {self.prog} --help\n")


def environment_problem() -> str | None:
    """One line saying why this process's environment cannot run a command, or None."""
    return mujoco_gl_problem()


def exit_if_unusable() -> None:
    problem = environment_problem()
    if problem:
        print(f"error: {problem}", file=sys.stderr)
        raise SystemExit(2)


exit_if_unusable()

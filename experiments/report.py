"""The header every benchmark report starts with: what ran, where, when and from which commit."""
from __future__ import annotations

import datetime
import sys

import jax

from pddpg_jax import provenance


COMMIT = provenance.commit()  # when the script starts: the code that ran, not HEAD when its report is written


def header(name: str, *extra: str) -> list[str]:
    """Markdown lines: '# name: date, commit', the device and JAX, the command, `extra`, a blank line."""
    now = datetime.datetime.now(datetime.timezone.utc)
    return [f"# {name}: {now:%Y-%m-%d %H:%M} UTC, commit {COMMIT}",
            f"device: {jax.devices()[0].device_kind} ({jax.default_backend()}), jax {jax.__version__}",
            f"command: `python {' '.join(sys.argv)}`", *extra, ""]


def write(path: str | None, lines: list[str]) -> None:
    if path:
        with open(path, "w") as f:
            f.write("\n".join(lines) + "\n")

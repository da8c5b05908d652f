"""Command-line configuration: Hydra config groups and `key=value` overrides -> (Config, RunOptions).

Errors of any kind (unknown group option or key, bad type, value out of range) become one
`UsageError` line naming the bad value and what is allowed; the CLI prints it and exits with 2.
"""
from __future__ import annotations

import dataclasses
import os
import pathlib
from typing import Sequence

from pddpg_jax.config import SECTIONS, Config, ConfigError, config_from_dict, from_dict

CONF_DIR = pathlib.Path(__file__).parent / "conf"
GROUPS = ("env", "noise", "algo")


class UsageError(Exception):
    """A bad command line; the message is one line for the user."""


@dataclasses.dataclass(frozen=True)
class RunOptions:
    dir: str | None = None          # run directory (default runs/<env>-<algo>-<noise>-<timestamp>)
    quiet: bool = False
    checkpoint_every: int = 25_000_000
    keep_checkpoints: int = 3
    save_buffer: bool = True
    tensorboard: bool = True
    plot: bool = True

    def __post_init__(self):
        if self.checkpoint_every < 0:
            raise ConfigError(f"run.checkpoint_every={self.checkpoint_every} must be >= 0")
        if self.keep_checkpoints < 1:
            raise ConfigError(f"run.keep_checkpoints={self.keep_checkpoints} must be >= 1")


def group_options(group: str) -> list[str]:
    return sorted(p.stem for p in (CONF_DIR / group).glob("*.yaml"))


def compose(overrides: Sequence[str]) -> dict:
    """The resolved config as a plain dict, from conf/ and the overrides."""
    from hydra import compose as hydra_compose, initialize_config_dir
    from hydra.errors import HydraException
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    for item in overrides:
        if "=" not in item:
            raise UsageError(f"argument {item!r} is not key=value; see --help")
        key, value = item.split("=", 1)
        if key in GROUPS and value not in group_options(key):
            raise UsageError(f"{key}={value!r} is not valid; valid: {', '.join(group_options(key))}")
    try:
        with initialize_config_dir(config_dir=str(CONF_DIR), version_base=None):
            cfg = hydra_compose(config_name="config", overrides=list(overrides))
        return OmegaConf.to_container(cfg, resolve=True)
    except (HydraException, OmegaConfBaseException) as e:
        raise UsageError(_one_line(e)) from None


def _one_line(e: Exception) -> str:
    text = " ".join(str(e).split())
    if "not in struct" in text or "Could not override" in text:
        key = text.split("'")[1] if "'" in text else text
        section = key.split(".")[0]
        known = {**SECTIONS, "run": RunOptions}
        if "." in key and section in known:
            fields = ", ".join(f.name for f in dataclasses.fields(known[section]))
            return f"unknown key {key!r}; valid keys of {section}: {fields}"
        return f"unknown key {key!r}; valid: algo, {', '.join(known)}, seed, resume"
    return text


def parse(overrides: Sequence[str]) -> tuple[Config, RunOptions, str | None, dict]:
    """(Config, RunOptions, resume dir or None, the resolved dict) from command-line overrides."""
    resolved = compose(overrides)
    return split(resolved) + (resolved,)


def split(resolved: dict) -> tuple[Config, RunOptions, str | None]:
    """(Config, RunOptions, resume) from a resolved dict; a bad value is a UsageError."""
    values = dict(resolved)
    resume = values.pop("resume", None)
    try:
        run = from_dict(RunOptions, values.pop("run", None) or {}, prefix="run")
        return config_from_dict(values), run, resume
    except (ConfigError, TypeError) as e:
        raise UsageError(str(e)) from None


def saved_config(run_dir: str) -> dict:
    """The resolved config a run directory was started with (its config.yaml)."""
    import yaml

    path = os.path.join(run_dir, "config.yaml")
    if not os.path.isfile(path):
        raise FileNotFoundError(f"{run_dir!r} is not a run directory (no config.yaml)")
    with open(path) as f:
        return yaml.safe_load(f)


def help_text() -> str:
    from omegaconf import OmegaConf
    base = OmegaConf.load(CONF_DIR / "config.yaml")
    lines = ["usage: python -m pddpg_jax.run [key=value ...] [--print-config] [--help]", "",
             "Train Prioritized DDPG (or DDPG) on a Brax/MJX environment.", "", "Config groups:"]
    for g in GROUPS:
        lines.append(f"  {g}={'|'.join(group_options(g))}")
    lines += ["", "Options (section.field=value; defaults shown; env and noise groups may change some):"]
    for section, fields in OmegaConf.to_container(base).items():
        if section == "defaults":
            continue
        if not isinstance(fields, dict):
            lines.append(f"  {section}={fields}")
            continue
        lines += [f"  {section}.{k}={v}" for k, v in fields.items()]
    lines += ["", "Examples:",
              "  python -m pddpg_jax.run env=ant noise=adaptive",
              "  python -m pddpg_jax.run env=hopper algo=ddpg noise=ou seed=3 train.total_steps=2e6",
              "  python -m pddpg_jax.run env=ant --print-config",
              "  python -m pddpg_jax.run resume=runs/ant-pddpg-adaptive-20260101-120000"]
    return "\n".join(lines)


def default_run_dir(cfg: Config, now: str) -> str:
    algo = "pddpg" if cfg.replay.prioritized else "ddpg"
    return os.path.join("runs", f"{cfg.env.name}-{algo}-{cfg.noise.kind}-{now}")

"""Command-line configuration: Hydra config groups and `key=value` overrides -> (Config, RunOptions).

The defaults are the dataclasses' own (`pddpg_jax.config` and `RunOptions` below): they are
given to Hydra as the config `base`, so the YAML files under conf/ hold only what a group
changes; the env group's options are the env registry's (pddpg_jax.env_registry), stored here as
Hydra groups where they are not a YAML recipe under conf/env/. Errors of any kind (unknown group option
or key, bad type, value out of range, a noise option of another noise kind) become one `UsageError` line
naming the bad value and what is allowed; the CLI prints it and exits with 2.
"""
from __future__ import annotations

import dataclasses
import pathlib
from typing import Sequence

from pddpg_jax import env_registry
from pddpg_jax.config import SECTIONS, Config, ConfigError, config_from_dict, from_dict, knob, noise_fields

CONF_DIR = pathlib.Path(__file__).parent / "conf"
GROUPS = ("env", "noise", "algo", "preset")


class UsageError(Exception):
    """A bad command line; the message is one line for the user."""


@dataclasses.dataclass(frozen=True)
class RunOptions:
    """How to run (not what): the only options that may change when a run is resumed."""
    dir: str | None = knob(None, "run directory (default runs/<env>-<algo>-<noise>-<timestamp>)")
    quiet: bool = knob(False, "no progress bar; one log line per evaluation")
    devices: int = knob(0, "split the envs over this many local devices (0: all of them)")
    checkpoint_every: int = knob(25_000_000, "env steps between checkpoints (0: only at the end)")
    keep_checkpoints: int = knob(3, "checkpoints kept")
    save_buffer: str = knob("last", "which checkpoints hold the replay buffer: all | last (the newest: resume stays "
                                    "exact) | none (resume refills it)")
    tensorboard: bool = knob(True, "write TensorBoard scalars")
    plot: bool = knob(True, "write learning_curve.png at the end")

    def __post_init__(self):
        # true / false, the old boolean form: every checkpoint / none.
        object.__setattr__(self, "save_buffer", {"true": "all", "false": "none"}.get(self.save_buffer, self.save_buffer))
        if self.save_buffer not in ("all", "last", "none"):
            raise ConfigError(f"run.save_buffer={self.save_buffer!r} is not valid; valid: all, last, none")
        if self.devices < 0:
            raise ConfigError(f"run.devices={self.devices} must be >= 0 (0: all local devices)")
        if self.checkpoint_every < 0:
            raise ConfigError(f"run.checkpoint_every={self.checkpoint_every} must be >= 0")
        if self.keep_checkpoints < 1:
            raise ConfigError(f"run.keep_checkpoints={self.keep_checkpoints} must be >= 1")


# Every section a `section.field=value` key can name: the Config's and the command line's own.
KEY_SECTIONS = {**SECTIONS, "run": RunOptions}


def _plain(value):
    return list(value) if isinstance(value, tuple) else value


def base_config() -> dict:
    """Every option with its default, as Hydra's `base` config (tuples as YAML lists)."""
    cfg, run = Config(), RunOptions()
    sections = {name: {f.name: _plain(getattr(getattr(cfg, name), f.name)) for f in dataclasses.fields(cls)}
                for name, cls in SECTIONS.items()}
    return {"seed": cfg.seed, "resume": None, **sections,
            "run": {f.name: getattr(run, f.name) for f in dataclasses.fields(RunOptions)}}


def group_options(group: str) -> list[str]:
    """The group's options: env's are the registry's names (env_registry); another group's are its YAML files."""
    if group == "env":
        return list(env_registry.names())
    root = CONF_DIR / group
    return sorted(p.relative_to(root).with_suffix("").as_posix() for p in root.rglob("*.yaml"))


def env_lines(indent: str = "  ", width: int = 100) -> list[str]:
    """The env names grouped by source, a line (wrapped at `width`) per source: 39 names in one line were
    730 characters."""
    import textwrap

    lines = []
    for key, source in env_registry.SOURCES.items():
        lines += textwrap.wrap(f"{source.label}: {', '.join(env_registry.names(key))}", width, initial_indent=indent,
                               subsequent_indent=indent + "    ", break_on_hyphens=False)
    return lines


def bad_group_option(group: str, value: str) -> str:
    """The one line for an unknown group option: the closest one, and the valid ones (env's: where to list them)."""
    import difflib

    if group == "env":
        return env_registry.bad_name(value)
    options = group_options(group)
    close = difflib.get_close_matches(value, options, n=1, cutoff=0.75)
    guess = f" (did you mean {group}={close[0]}?)" if close else ""
    return f"{group}={value!r} is not valid{guess}; valid: {', '.join(options)}"


def _store(name: str, node: dict) -> None:
    from hydra.core.config_store import ConfigStore
    ConfigStore.instance().store(name=name, node=node)


def _store_env_groups() -> None:
    """The env= options that the registry holds (those without a YAML recipe under conf/env/), as Hydra groups."""
    from hydra.core.config_store import ConfigStore
    for name in env_registry.names():
        node = env_registry.group(name)
        if node is not None:
            folder, _, leaf = f"env/{name}".rpartition("/")  # dmc/cheetah_run: option cheetah_run of group env/dmc
            ConfigStore.instance().store(group=folder, name=leaf, node=node, package="_global_")


def _hydra_compose(config_name: str, overrides: Sequence[str], with_choices: bool = False):
    from hydra import compose as hydra_compose, initialize_config_dir
    from hydra.errors import HydraException
    from omegaconf import OmegaConf, open_dict
    from omegaconf.errors import OmegaConfBaseException

    _store("base", base_config())
    _store_env_groups()
    try:
        with initialize_config_dir(config_dir=str(CONF_DIR), version_base=None):
            cfg = hydra_compose(config_name=config_name, overrides=list(overrides), return_hydra_config=with_choices)
            choices = None
            if with_choices:
                choices = {g: cfg.hydra.runtime.choices[g] for g in GROUPS}
                with open_dict(cfg):
                    del cfg["hydra"]
            return OmegaConf.to_container(cfg, resolve=True), choices
    except (HydraException, OmegaConfBaseException) as e:
        raise UsageError(_one_line(e)) from None


def _check_overrides(overrides: Sequence[str]) -> None:
    """What Hydra would accept but the user cannot have meant, refused before composing."""
    for item in overrides:
        if "=" not in item:
            raise UsageError(f"argument {item!r} is not key=value; see --help")
        key, value = item.split("=", 1)
        if key.lstrip("+~").startswith("hydra"):
            raise UsageError(f"{key}: Hydra's own options are not used here (no output or working directory is "
                             "made); set the run directory with run.dir=...")
        if key.startswith(("+", "~")):
            raise UsageError(f"{item!r}: options cannot be added or removed; set an existing one with key=value")
        if key in GROUPS and value not in group_options(key):
            raise UsageError(bad_group_option(key, value))
        problem = unknown_key(key)
        if problem:
            raise UsageError(problem)


def unknown_key(key: str) -> str | None:
    """The one line for a key that is no group and no knob of the config's sections (None if it is one)."""
    section, dot, field = key.partition(".")
    names = [f.name for f in dataclasses.fields(KEY_SECTIONS[section])] if section in KEY_SECTIONS else []
    if key in (*GROUPS, "seed", "resume") or (dot and field in names):
        return None
    if dot and section in KEY_SECTIONS:
        return f"unknown key {key!r}; valid keys of {section}: {', '.join(names)}"
    return f"unknown key {key!r}; valid: {', '.join(dict.fromkeys([*GROUPS, *KEY_SECTIONS]))}, seed, resume"


def _check_noise_options(overrides: Sequence[str], kind: str) -> None:
    """noise.X given on the command line must be an option of the chosen noise kind."""
    used = noise_fields(kind)
    for item in overrides:
        key = item.split("=", 1)[0]
        section, _, field = key.partition(".")
        if section != "noise" or field in used or field == "kind":
            continue
        owners = [k for k in ("gaussian", "ou", "adaptive") if field in noise_fields(k)]
        if owners:
            raise UsageError(f"{key} is an option of noise={'|'.join(owners)}, not of noise={kind}; "
                             f"noise={kind} takes {', '.join(f'noise.{f}' for f in used) or 'no options'}")


# Options that only prioritized replay reads: given with i.i.d. uniform replay (algo=ddpg) they would do nothing.
PRIORITIZED_ONLY = ("alpha", "beta0", "eps", "weights_max")


def _check_replay_options(overrides: Sequence[str], algo: str, prioritized: bool) -> None:
    """algo is the one source of the replay kind: replay.prioritized given beside it must agree with it,
    and prioritized replay's options need prioritized replay (else PER would run under a "ddpg" name,
    or an alpha would do nothing)."""
    given = dict(item.split("=", 1) for item in overrides if "=" in item)
    if "algo" in given and "replay.prioritized" in given and prioritized != (algo == "pddpg"):
        raise UsageError(f"replay.prioritized={given['replay.prioritized']} contradicts algo={algo}; the replay kind "
                         "is algo's: algo=pddpg (prioritized replay) or algo=ddpg (i.i.d. uniform replay)")
    for field in PRIORITIZED_ONLY:
        if not prioritized and f"replay.{field}" in given:
            how = f"algo={algo}" if "replay.prioritized" not in given else "replay.prioritized=false"
            raise UsageError(f"replay.{field} is an option of prioritized replay (algo=pddpg); {how} runs i.i.d. "
                             f"uniform replay, which has no replay.{field}")


def compose(overrides: Sequence[str]) -> dict:
    """The resolved config as a plain dict (with the chosen groups under "choices"), from conf/
    and the overrides."""
    _check_overrides(overrides)
    resolved, choices = _hydra_compose("config", overrides, with_choices=True)
    _check_noise_options(overrides, resolved["noise"]["kind"])
    _check_replay_options(overrides, choices["algo"], bool(resolved["replay"]["prioritized"]))
    return {"choices": choices, **resolved}


def compose_onto(saved: dict, overrides: Sequence[str]) -> dict:
    """`section.field=value` overrides applied by Hydra onto a saved resolved config (for resume)."""
    _check_overrides(overrides)
    if any(item.split("=", 1)[0] in GROUPS for item in overrides):
        raise ValueError("compose_onto takes section.field overrides only")
    node = {k: v for k, v in saved.items() if k != "choices"}
    _store("_saved_run", node)
    resolved, _ = _hydra_compose("_saved_run", overrides)
    return {"choices": saved.get("choices"), **resolved}


def _one_line(e: Exception) -> str:
    """Hydra's message (unknown keys are refused before composing: unknown_key) on one line."""
    return " ".join(str(e).split())


def resume_of(overrides: Sequence[str]) -> str | None:
    """The run directory that `resume=DIR` names (the last one given), or None: a resumed run's config is
    its saved one, so the defaults are not composed (nor validated) with its overrides."""
    values = [item.split("=", 1)[1] for item in overrides if item.startswith("resume=")]
    return values[-1] if values and values[-1] not in ("", "null", "None") else None


def parse(overrides: Sequence[str]) -> tuple[Config, RunOptions, str | None, dict]:
    """(Config, RunOptions, resume dir or None, the resolved dict) from command-line overrides."""
    resolved = compose(overrides)
    return split(resolved) + (resolved,)


def config_from_cli(overrides: Sequence[str] = ()) -> Config:
    """The `Config` that `python -m pddpg_jax.run <overrides>` trains: the same groups, presets and
    `section.field=value` overrides, e.g. `config_from_cli(["env=inverted_pendulum"])` is the CLI's CPU
    recipe (a bare `Config(env="inverted_pendulum")` keeps the library's ant-sized defaults). How to run
    (`run.*`, `resume=`) is the command line's alone and is refused here; bad input is a `UsageError`."""
    overrides = list(overrides)
    cli_only = [item for item in overrides if item.startswith(("run.", "resume="))]
    if cli_only:
        raise UsageError(f"{cli_only[0]!r} is a command-line option (how to run), not part of a Config")
    return parse(overrides)[0]


def split(resolved: dict) -> tuple[Config, RunOptions, str | None]:
    """(Config, RunOptions, resume) from a resolved dict; a bad value is a UsageError."""
    values = {k: v for k, v in resolved.items() if k != "choices"}
    resume = values.pop("resume", None)
    try:
        run = from_dict(RunOptions, values.pop("run", None) or {}, prefix="run")
        return config_from_dict(values), run, resume
    except (ConfigError, TypeError) as e:
        raise UsageError(str(e)) from None


def _option_lines(section: str, cls) -> list[str]:
    lines = []
    for f in dataclasses.fields(cls):
        default = _plain(f.default)
        value = "null" if default is None else str(default).lower() if isinstance(default, bool) else default
        kinds = f.metadata.get("kinds")
        doc = f.metadata.get("doc", "") + (f" [noise={'|'.join(kinds)}]" if kinds else "")
        lines.append(f"  {f'{section}.{f.name}={value}':<38} {doc}")
    return lines


def help_text() -> str:
    import textwrap

    lines = ["usage: python -m pddpg_jax.run [key=value ...] [--print-config] [--list-envs] [--help]", "",
             *textwrap.wrap("Train Prioritized DDPG (or DDPG) on a Brax/MJX environment, a DM Control Suite task "
                            "(env=dmc/<task>: MuJoCo Playground on MJX, pip install -e '.[dmc]') or a gymnax task "
                            "(env=gymnax/<id>: pip install -e '.[gymnax]').", 100), "", "Config groups:"]
    for g in GROUPS:
        if g == "env":
            lines += [f"  {g}=, by source (--list-envs: one a line):", *env_lines("    ")]
        else:
            lines += [f"  {g}={'|'.join(group_options(g))}"]
    lines += ["", "Options (section.field=value, with the library's defaults; a group may change some):",
              f"  {'seed=0':<38} the run's seed",
              f"  {'resume=null':<38} a run directory to continue from its latest checkpoint"]
    for section, cls in KEY_SECTIONS.items():
        lines += _option_lines(section, cls)
    lines += ["", "Examples:",
              "  python -m pddpg_jax.run env=ant noise=adaptive",
              "  python -m pddpg_jax.run env=hopper algo=ddpg noise=ou seed=3 train.total_steps=2e6",
              "  python -m pddpg_jax.run env=dmc/cheetah_run noise=adaptive",
              "  python -m pddpg_jax.run env=ant --print-config",
              "  python -m pddpg_jax.run resume=runs/ant-pddpg-adaptive-20260101-120000"]
    return "\n".join(lines)


def resume_config(path: str, overrides: list[str]) -> tuple[Config, RunOptions, dict]:
    """The saved config of a run with `run.*` overrides applied; any other override must repeat
    the saved value (a config group its saved choice), else a UsageError names what differs."""
    from pddpg_jax import rundir

    try:
        saved = rundir.saved_config(path)
    except FileNotFoundError as e:
        raise UsageError(f"resume={e}") from None
    except rundir.RunDirError as e:
        raise UsageError(str(e)) from None
    overrides = [o for o in overrides if not o.startswith("resume=")]
    groups = [o.split("=", 1) for o in overrides if o.split("=", 1)[0] in GROUPS]
    choices = saved.get("choices") or {}
    conflicts = [group for group, value in groups if choices.get(group) != value]
    resolved = compose_onto(saved, [o for o in overrides if o.split("=", 1)[0] not in GROUPS])
    # What changed first, before the new values are validated: a changed train.total_steps is named as a
    # change, not as the learning_starts it would no longer exceed.
    conflicts += _changed_keys(saved, resolved)
    if conflicts:
        raise UsageError(f"cannot resume {path!r} with a different config ({', '.join(sorted(set(conflicts)))}); "
                         "only run.* options may change on resume")
    saved_cfg, _, _ = split(saved)
    resolved = {**resolved, "run": {**resolved["run"], "dir": path}, "resume": path}
    return saved_cfg, split(resolved)[1], resolved


def _changed_keys(saved: dict, resolved: dict) -> list[str]:
    """The keys outside run.* (and the resume and choices entries) whose value differs."""
    what = lambda d: _flat({k: v for k, v in d.items() if k not in ("run", "resume", "choices")})
    flat_a, flat_b = what(saved), what(resolved)
    return [k for k in flat_b if flat_a.get(k) != flat_b[k]]


def _flat(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out

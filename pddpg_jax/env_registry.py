"""Every env name, in one table: how to make the env, and what its `env=<name>` group sets.

The command line's groups and `--list-envs`, `--help`, the error for a bad name, config validation and
`envs.make_env` all read `ENVS`. Importing this module is cheap (the standard library only): a source's
package (Brax, MuJoCo Playground, gymnax) is imported only when one of its envs is made.

A name is Brax's own (`ant`), `dmc/<task>` (MuJoCo Playground's DM Control Suite on MJX, its
CamelCase name in snake-case: CheetahRun is dmc/cheetah_run) or `gymnax/<id>` (gymnax's id).
An env's group is `EnvSpec.group` over the library's defaults, or, where that is None, a YAML file
conf/env/<name>.yaml: a tuned recipe, kept beside the reasons for each of its values.
"""
from __future__ import annotations

import copy
import dataclasses
import importlib.util
import re
from typing import Any, Callable, Mapping


def _make_brax(task: str, backend: str):
    from pddpg_jax.sources import brax_envs
    return brax_envs.make(task, backend)


def _make_dmc(task: str, backend: str):
    from pddpg_jax.sources import dmc
    return dmc.PlaygroundEnv(task)


def _make_gymnax(task: str, backend: str):
    from pddpg_jax.sources import gymnax_envs
    return gymnax_envs.GymnaxEnv(task)


@dataclasses.dataclass(frozen=True)
class Source:
    label: str                      # how --help names it
    make: Callable[[str, str], Any]  # (its own name of the task, backend) -> the unbatched Brax-style env
    module: str | None = None       # the package that an extra installs, or None: a core dependency
    extra: str | None = None        # that pip extra


SOURCES = {
    "brax": Source("Brax (MJX)", _make_brax),
    "dmc": Source("DM Control Suite (the dmc extra)", _make_dmc, "mujoco_playground", "dmc"),
    "gymnax": Source("gymnax (the gymnax extra)", _make_gymnax, "gymnax", "gymnax"),
}


@dataclasses.dataclass(frozen=True)
class EnvSpec:
    name: str                    # ours, as env= takes it
    source: str                  # a key of SOURCES
    task: str                    # the source's own name of it
    group: Mapping | None = None  # what env=<name> sets besides env.name; None: conf/env/<name>.yaml


def _brax(task: str, **group) -> EnvSpec:
    return EnvSpec(task, "brax", task, group)


def _recipe(source: str, task: str) -> EnvSpec:
    return EnvSpec(task if source == "brax" else f"{source}/{task}", source, task)


def snake_case(name: str) -> str:
    """Playground's CamelCase DMC name in snake-case: CartpoleBalance -> cartpole_balance."""
    return re.sub(r"(?<!^)(?=[A-Z])", "_", name).lower()


def _dmc(task: str, total_steps: int, **env) -> EnvSpec:
    """A DMC task with Playground's own settings (its env config and its off-policy config,
    config/dm_control_suite_params.brax_sac_config): 1,000-step episodes without termination, action
    repeat, discount, budget, num_envs, batch, updates per step and warm-up. Not yet tuned on a GPU."""
    return EnvSpec(f"dmc/{snake_case(task)}", "dmc", task, {
        "env": {"episode_length": 1000, "action_repeat": 1, **env},
        "agent": {"gamma": 0.99},
        "train": {"total_steps": total_steps, "num_envs": 128, "batch_size": 512, "updates_per_iteration": 8,
                  "learning_starts": 8192}})


# 4 line-search steps instead of MuJoCo's 50, the solver's iterations kept: the same trajectories under random
# actions to float precision, and fewer solver steps (experiments/results/env_step.md).
_FEWER_LINE_SEARCHES = {"env": {"ls_iterations": 4}}
_5M, _10M = 5_000_000, 10_000_000

ENVS: Mapping[str, EnvSpec] = {spec.name: spec for spec in (
    _brax("ant"),
    _brax("fast", env={"episode_length": 100}),  # Brax's physics-free toy env, for tests and smoke runs
    _brax("halfcheetah", **_FEWER_LINE_SEARCHES),
    _brax("hopper", **_FEWER_LINE_SEARCHES),
    _brax("humanoid"),
    _brax("humanoidstandup", **_FEWER_LINE_SEARCHES),
    _recipe("brax", "inverted_double_pendulum"),
    _recipe("brax", "inverted_pendulum"),
    _brax("pusher"),
    _recipe("brax", "reacher"),
    _brax("swimmer"),
    _brax("walker2d", **_FEWER_LINE_SEARCHES),
    _dmc("AcrobotSwingup", _10M),
    _dmc("AcrobotSwingupSparse", _10M),
    _dmc("BallInCup", _5M),
    _dmc("CartpoleBalance", _5M),
    _dmc("CartpoleBalanceSparse", _5M),
    _dmc("CartpoleSwingup", _5M),
    _dmc("CartpoleSwingupSparse", _5M),
    # Its reset settles the cheetah for 200 physics steps: run every step ("fresh"), it made training 12 times
    # slower in env steps than walker_walk on an H100; drawn once a chunk, every episode still starts fresh
    # (100-step chunks, 1,000-step episodes).
    _dmc("CheetahRun", _10M, reset="ahead"),
    _dmc("FingerSpin", _10M),
    _dmc("FingerTurnEasy", _10M),
    _dmc("FingerTurnHard", _10M),
    _dmc("FishSwim", _5M),
    _dmc("HopperHop", _10M),
    _dmc("HopperStand", _10M),
    _dmc("HumanoidRun", _5M),
    _dmc("HumanoidStand", _5M),
    _dmc("HumanoidWalk", _10M),
    # Playground's SAC config sets action repeat 4 and 10M steps for "PendulumSwingUp", which its registry spells
    # PendulumSwingup, so neither applies there: they are what it means.
    _dmc("PendulumSwingup", _10M, action_repeat=4),
    _dmc("PointMass", _5M),
    _dmc("ReacherEasy", _5M),
    _dmc("ReacherHard", _5M),
    _dmc("SwimmerSwimmer6", _10M),
    _dmc("WalkerRun", _10M),
    _dmc("WalkerStand", _5M),
    _dmc("WalkerWalk", _5M),
    _recipe("gymnax", "MountainCarContinuous-v0"),
    _recipe("gymnax", "Pendulum-v1"),
)}


def names(source: str | None = None) -> tuple[str, ...]:
    """Every env name (or a source's), in the table's order: Brax's, then dmc/, then gymnax/."""
    return tuple(n for n, spec in ENVS.items() if source in (None, spec.source))


def group(name: str) -> dict | None:
    """What env=<name> sets over the defaults (a config dict), or None where conf/env/<name>.yaml does."""
    spec = ENVS[name]
    if spec.group is None:
        return None
    group = copy.deepcopy(dict(spec.group))  # the caller's to change
    return {**group, "env": {"name": name, **group.get("env", {})}}


def _squashed(name: str) -> str:
    return re.sub(r"[^a-z0-9]", "", name.lower())


def meant(name: str) -> str | None:
    """The env that a name spelt another way means: a source's own name (dmc/CartpoleBalance, CartpoleBalance,
    Pendulum-v1) or ours in other case or without underscores (HalfCheetah); None if none."""
    key = _squashed(name)
    return next((n for n, spec in ENVS.items() if key in (_squashed(n), _squashed(spec.task))), None)


def bad_name(name: str) -> str:
    """The one line for an unknown env name: the name it means or most likely means, and where the valid ones are."""
    import difflib

    right, close = meant(name), difflib.get_close_matches(name, names(), n=1, cutoff=0.75)
    hint = f" (its name here is env={right})" if right else f" (did you mean env={close[0]}?)" if close else ""
    return f"env={name!r} is not valid{hint}; python -m pddpg_jax.run --list-envs lists the {len(ENVS)} valid names"


class MissingExtra(ImportError):
    """A source env whose package is not installed; the message is one line naming the pip command."""


def missing_extra(name: str) -> str | None:
    """The one line saying which extra env `name` needs, if its package is not installed; else None."""
    source = SOURCES[ENVS[name].source] if name in ENVS else None
    if source is None or source.module is None or importlib.util.find_spec(source.module) is not None:
        return None
    return f"env={name} needs the {source.module} package: pip install -e '.[{source.extra}]'"


def make(name: str, backend: str = "mjx"):
    """The unbatched Brax-style env of a name; ValueError for an unknown one, MissingExtra for a missing package."""
    if name not in ENVS:
        raise ValueError(bad_name(name))
    problem = missing_extra(name)
    if problem:
        raise MissingExtra(problem)
    spec = ENVS[name]
    return SOURCES[spec.source].make(spec.task, backend)

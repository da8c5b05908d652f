"""Env sources other than Brax, by name: `dmc/<task>` (MuJoCo Playground's DM Control Suite on MJX)
and `gymnax/<id>` (gymnax's continuous-action classic tasks).

Each source is one small adapter (dmc.py, gymnax_envs.py) to the Brax `Env` interface that
envs.vectorize wraps (its EpisodeWrapper sets the time limit, AutoReset the fresh resets). The names
are listed here without importing the sources, so `--help` and config validation work without the
extras; a source is imported only when one of its envs is made.
"""
from __future__ import annotations

import importlib.util

# Playground's DM Control Suite names (registry.dm_control_suite.ALL_ENVS), by our snake-case name.
DMC_TASKS = {
    "acrobot_swingup": "AcrobotSwingup", "acrobot_swingup_sparse": "AcrobotSwingupSparse",
    "ball_in_cup": "BallInCup", "cartpole_balance": "CartpoleBalance",
    "cartpole_balance_sparse": "CartpoleBalanceSparse", "cartpole_swingup": "CartpoleSwingup",
    "cartpole_swingup_sparse": "CartpoleSwingupSparse", "cheetah_run": "CheetahRun", "finger_spin": "FingerSpin",
    "finger_turn_easy": "FingerTurnEasy", "finger_turn_hard": "FingerTurnHard", "fish_swim": "FishSwim",
    "hopper_hop": "HopperHop", "hopper_stand": "HopperStand", "humanoid_stand": "HumanoidStand",
    "humanoid_walk": "HumanoidWalk", "humanoid_run": "HumanoidRun", "pendulum_swingup": "PendulumSwingup",
    "point_mass": "PointMass", "reacher_easy": "ReacherEasy", "reacher_hard": "ReacherHard",
    "swimmer_swimmer6": "SwimmerSwimmer6", "walker_run": "WalkerRun", "walker_stand": "WalkerStand",
    "walker_walk": "WalkerWalk",
}
GYMNAX_IDS = ("Pendulum-v1", "MountainCarContinuous-v0")  # gymnax's continuous-action classic-control envs

# source -> (the module its adapter imports, the pip extra that installs it)
_SOURCES = {"dmc": ("mujoco_playground", "dmc"), "gymnax": ("gymnax", "gymnax")}
SOURCE_ENV_NAMES = tuple(f"dmc/{t}" for t in DMC_TASKS) + tuple(f"gymnax/{i}" for i in GYMNAX_IDS)


class MissingExtra(ImportError):
    """A source env whose package is not installed; the message is one line naming the pip command."""


def missing_extra(name: str) -> str | None:
    """The one line saying which extra env `name` needs, if its package is not installed; else None."""
    source = name.split("/", 1)[0]
    if name not in SOURCE_ENV_NAMES:
        return None
    module, extra = _SOURCES[source]
    if importlib.util.find_spec(module) is None:
        return f"env={name} needs the {module} package: pip install -e '.[{extra}]'"
    return None


def make(name: str):
    """The unbatched Brax-style env of a source name (one of SOURCE_ENV_NAMES)."""
    problem = missing_extra(name)
    if problem:
        raise MissingExtra(problem)
    source, task = name.split("/", 1)
    if source == "dmc":
        from pddpg_jax.sources import dmc
        return dmc.PlaygroundEnv(DMC_TASKS[task])
    from pddpg_jax.sources import gymnax_envs
    return gymnax_envs.GymnaxEnv(task)

"""Brax's own envs by name, on MJX (or another Brax backend)."""
from __future__ import annotations

import contextlib
import io
import warnings

# MJX prints "Failed to import warp" when its optional Warp backend is absent; it is not used here.
with warnings.catch_warnings(), contextlib.redirect_stdout(io.StringIO()):
    warnings.simplefilter("ignore")
    from brax import envs as brax_envs
    from brax.envs.base import Env, PipelineEnv


def make(name: str, backend: str = "mjx") -> Env:
    """Brax's env `name` on `backend` ("fast", the toy env without physics, has none)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # brax warns that its own pipelines are unmaintained
        if name == "fast":
            return brax_envs.get_environment("fast")
        if name == "swimmer" and backend == "mjx":
            return _mjx_swimmer()
        return brax_envs.get_environment(name, backend=backend)


def _mjx_swimmer() -> Env:
    """Brax's Swimmer accepts only backend="generalized", but MJX simulates its model, fluid drag
    (opt.viscosity and opt.density) included: build it as Brax does, then give it the MJX pipeline."""
    env = brax_envs.get_environment("swimmer", backend="generalized")
    PipelineEnv.__init__(env, sys=env.sys, backend="mjx", n_frames=env._n_frames)
    return env

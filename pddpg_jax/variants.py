"""The paper's variants, {DDPG, PDDPG} x {none, gaussian, ou, adaptive}, as data.

A variant is "algo:noise" (ddpg: i.i.d. uniform replay, pddpg: proportional PER). `variant_config`
gives a variant's own config (a lean program of its own). A grid is one program for several
variants' runs, each run traced with its variant's own noise and replay (pddpg_jax.runs.Grid):

    names = variants.runs_of(variants.VARIANTS, seeds=10)        # one variant per run, variant-major
    grid = pj.make_trainer(cfg, variants=names)                   # cfg's other fields, shared
    state = jax.jit(grid.init)(keys)                              # keys: (80,), one per run
    state, metrics = jax.jit(grid.run_chunk)(state)               # metrics: (80,) each
"""
from __future__ import annotations

from typing import Sequence

import jax
import jax.numpy as jnp

from pddpg_jax.config import NOISE_KINDS, Config, Hyperparams, hyperparams

ALGOS = {"ddpg": False, "pddpg": True}  # algo -> replay.prioritized
VARIANTS = tuple(f"{algo}:{noise}" for algo in ALGOS for noise in NOISE_KINDS)


def parse(variant: str) -> tuple[str, str]:
    """("ddpg" | "pddpg", noise kind) of "algo:noise"; a ValueError names the valid ones."""
    if variant not in VARIANTS:
        raise ValueError(f"variant {variant!r} is not valid; valid: {', '.join(VARIANTS)}")
    algo, noise = variant.split(":")
    return algo, noise


def variant_config(cfg: Config, variant: str) -> Config:
    """cfg as the single-variant program of `variant`."""
    algo, noise = parse(variant)
    return cfg.replace(noise={"kind": noise}, replay={"prioritized": ALGOS[algo]})


def runs_of(variants: Sequence[str], seeds: int) -> list[str]:
    """The variant of each of a grid's runs: `seeds` runs of each, variant-major (run v * seeds + k is
    seed k of variants[v])."""
    for v in variants:
        parse(v)
    return [v for v in variants for _ in range(seeds)]


def grid_hyperparams(cfg: Config, variants: Sequence[str], seeds: int) -> Hyperparams:
    """Hyperparams of `seeds` runs of each variant, stacked variant-major (run v * seeds + k is
    seed k of variants[v]): each variant's own traced values, e.g. alpha 0 for DDPG."""
    return stack([hyperparams(variant_config(cfg, v)) for v in runs_of(variants, seeds)])


def stack(rows: Sequence[Hyperparams]) -> Hyperparams:
    """Several runs' Hyperparams as one, with a leading run axis (what vmap takes)."""
    return jax.tree.map(lambda *x: jnp.stack(x), *rows)

"""End to end on a source env: PDDPG with gymnax/Pendulum-v1's own env-group defaults (64-64 nets,
8 envs, U = 4, batch 128, adaptive parameter noise, gamma 0.99, tau 0.05) swings the pendulum up
within 8,000 env steps per seed; two seeds in one vmapped program.

A seed's score is its mean eval return (8 episodes of 200 steps) over the last two evaluations, at 6k
and 8k env steps; the lower of the two seeds' scores must reach THRESHOLD. A learned policy scores
about -150; an untrained one about -1,200 (the sweep's untrained policies: -1,044 to -1,243).
Measured on this project's 2-core CPU with tests/learning_margins_pendulum.py (its planted bugs are
tests/learning_margins.py's), the two seeds' scores:
  as it is, seed keys 0 and 1                -156 and -147 (key 0, the test), -162 and -186 (key 1)
  TD target r - gamma Q' (sign flipped)      -1,302 and -1,513
  gamma ignored (target r)                   -1,656 and -1,509
  actor descends Q (loss sign)               -1,562 and -1,613
  random actions until the last iteration    -1,214 and -1,238 (the untrained actor)
"""
from __future__ import annotations

import jax
import numpy as np
import pytest

import pddpg_jax as pj
from pddpg_jax import cli_config

pytest.importorskip("gymnax")

SEEDS = 2
STEPS = 8000
THRESHOLD = -400.0  # of about -150 (learned) and -1,200 (untrained)


def pendulum_config(*overrides: str) -> pj.Config:
    return cli_config.parse(["env=gymnax/Pendulum-v1", f"train.total_steps={STEPS}", *overrides])[0]


def final_scores(cfg: pj.Config, seed: int = 0) -> np.ndarray:
    keys = jax.random.split(jax.random.PRNGKey(seed), SEEDS)
    _, metrics = jax.jit(jax.vmap(pj.make_train(cfg)))(keys)
    evals = np.asarray(metrics["eval_return"])
    return evals[:, -2:].mean(axis=1)


def test_pddpg_swings_up_gymnax_pendulum_with_its_group_defaults():
    scores = final_scores(pendulum_config())
    assert scores.min() >= THRESHOLD, f"seeds' mean eval return over the last two evaluations {scores.round(0)}"

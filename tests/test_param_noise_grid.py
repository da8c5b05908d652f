"""preset=paper's parameter noise inside the paper's grid program acts where its adaptation says.

At the preset's 80 envs per run and U = 40, an episode spans 40 x its length in updates: a copy of the
perturbed actor held for the episode (baselines' form, noise.perturbed_copy) drifts from the current actor
by the actor's own change, so the envs explore further than delta. The preset holds each env's direction
eps instead and acts with the current actor and sigma: the acting distance is the adapted one.
"""
import pathlib
import sys

import jax
import numpy as np
import pytest

sys.path.insert(0, str(pathlib.Path(__file__).parents[1] / "experiments"))
import paper  # noqa: E402

EPISODE_CHUNKS = 8   # Pendulum-v1's 200-step episodes in chunks of 25 env steps per env
SETTLE_EPISODES = 1  # sigma starts near where it settles; its first episode is left out


def acting_distances(perturbed_copy: bool):
    """Per-chunk logged acting distances (chunks, runs), and which chunks changed any env's perturbation."""
    overrides = ["env=gymnax/Pendulum-v1", "preset=paper", "train.total_steps=1000000", "replay.capacity=100000",
                 "noise.sigma=0.02", f"noise.perturbed_copy={str(perturbed_copy).lower()}"]
    configs = paper.variant_configs(overrides, ["ddpg:adaptive", "pddpg:adaptive"], seeds=1)
    cfg = next(iter(configs.values()))[0]
    assert (cfg.train.num_envs, cfg.train.updates_per_iteration, cfg.train.iterations_per_chunk) == (80, 40, 25)
    hp, keys, _ = paper.program_inputs(configs, range(1))
    grid = paper.grid_trainer(configs, range(1))
    state = jax.jit(grid.init)(keys, hp)
    run_chunk = jax.jit(grid.run_chunk)
    distances, changed = [], []
    for _ in range((SETTLE_EPISODES + 2) * EPISODE_CHUNKS):
        before = state.noise[0].perturbation
        state, metrics = run_chunk(state)
        distances.append(np.asarray(metrics["param_noise_acting_distance"]))
        assert np.all(np.isfinite(metrics["param_noise_distance"])) and np.all(metrics["param_noise_sigma"] > 0)
        changed.append(any(not np.array_equal(a, b)
                           for a, b in zip(jax.tree.leaves(before), jax.tree.leaves(state.noise[0].perturbation))))
    return np.stack(distances), changed, cfg.noise.delta


@pytest.mark.parametrize("perturbed_copy", [False])
def test_the_grid_acts_within_one_and_a_half_delta_of_the_current_actor(perturbed_copy):
    """Each whole episode's mean acting distance, after the first, lies in [0.5, 1.5] x delta for both runs;
    measured on a 2-core CPU: 0.19-0.23 x ... (docs/paper.md, "Parameter noise"); with perturbed_copy=true (the
    planted bug) the same episodes averaged 0.36-0.40, above 1.5 delta = 0.3."""
    distances, changed, delta = acting_distances(perturbed_copy)
    # Every env's episode ends in the last iteration of chunks 7, 15, 23: the perturbations change there only.
    assert [c for c, x in enumerate(changed) if x] == [EPISODE_CHUNKS * (e + 1) - 1 for e in range(SETTLE_EPISODES + 2)]
    episodes = distances[SETTLE_EPISODES * EPISODE_CHUNKS:].reshape(2, EPISODE_CHUNKS, -1).mean(axis=1)
    assert np.all((0.5 * delta <= episodes) & (episodes <= 1.5 * delta)), episodes

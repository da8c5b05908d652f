"""The paper's grid as one program: every variant inside it is its own single-variant program."""

import pathlib
import sys

import jax
import numpy as np
import pytest

import pddpg_jax as pj
from helpers import leaves_close, small_config
from pddpg_jax import variants

sys.path.insert(0, str(pathlib.Path(__file__).parents[1] / "experiments"))
import paper  # noqa: E402  (the grid's configs, hyperparameters and keys, as the experiment makes them)


def test_variant_names_and_their_configs():
    assert len(variants.VARIANTS) == 8
    cfg = variants.variant_config(small_config(), "ddpg:ou")
    assert cfg.noise.kind == "ou" and not cfg.replay.prioritized
    assert variants.runs_of(["ddpg:none", "pddpg:adaptive"], seeds=2) == ["ddpg:none"] * 2 + ["pddpg:adaptive"] * 2
    hp = variants.grid_hyperparams(small_config(), ["ddpg:none", "pddpg:adaptive"], seeds=3)
    np.testing.assert_allclose(hp.alpha, [0, 0, 0, 0.6, 0.6, 0.6], rtol=1e-6)
    with pytest.raises(ValueError, match="ddpg:bogus.*valid"):
        variants.variant_config(small_config(), "ddpg:bogus")


# preset=paper, every loop option as the preset sets it (per-episode perturbations, sigma adapted on a uniform
# batch, time limits stored as terminal, the std floor, TF initialisers, the blocks sampler, ...), at a toy
# size: 8 envs of `fast` with 4-step episodes, one update of batch 16 per iteration (env step), 16-16 nets,
# and sigma adapted every 4 updates (the preset's 50 would come after the horizon), so that the horizon
# holds episode ends (perturbations redrawn) and adaptations.
TOY = ["env=fast", "env.episode_length=4", "train.num_envs=8", "train.updates_per_iteration=1", "train.batch_size=16",
       "replay.capacity=512", "agent.actor_hidden=[16,16]", "agent.critic_hidden=[16,16]", "train.num_eval_envs=2"]
ADAPT_EVERY = 4
# The horizon: one chunk of this many iterations (= updates). See the test's docstring.
HORIZON = 6


@pytest.fixture(scope="module")
def grid_run():
    """All 8 variants as experiments/paper.py runs them: one program, its configs, hyperparameters and keys
    (seed 0 of every variant: the same key), one chunk from init. Compiled once for the module."""
    names = list(variants.VARIANTS)
    toy = [*TOY, f"train.iterations_per_chunk={HORIZON}", f"train.total_steps={8 * HORIZON}"]
    configs = {v: (cfg.replace(noise={"adapt_every": ADAPT_EVERY}), resolved)
               for v, (cfg, resolved) in paper.variant_configs(toy, names, seeds=1).items()}
    hp, init_keys, _ = paper.program_inputs(configs, range(1))
    grid = paper.grid_trainer(configs, range(1))
    starts = jax.jit(grid.init)(init_keys, hp)
    states, metrics = jax.jit(grid.run_chunk)(starts)
    return names, configs, init_keys, grid, starts, states, metrics


def test_the_grid_runs_the_papers_loop_and_pairs_its_seeds(grid_run):
    names, configs, init_keys, _, starts, _, _ = grid_run
    cfg = configs[names[0]][0]
    # The preset's loop options reach the toy config (TOY overrides none of them).
    assert not cfg.noise.perturbed_copy and cfg.noise.adapt_batch == "uniform" and not cfg.agent.bootstrap_time_limits
    assert (cfg.agent.initializers, cfg.replay.method, cfg.train.learning_starts) == ("tf", "blocks", 0)
    for name in names:  # a variant's config is variants.variant_config of any other's
        assert variants.variant_config(cfg, name) == configs[name][0], name
    # Seed k has one key in every variant, so it starts alike in all 8: the same initial networks and env states.
    np.testing.assert_array_equal(jax.random.key_data(init_keys), np.broadcast_to(jax.random.key_data(init_keys[0]),
                                                                                 init_keys.shape))
    for part in (starts.agent.actor, starts.agent.critic, starts.env_state.obs):
        for leaf in jax.tree.leaves(part):
            np.testing.assert_array_equal(leaf, np.broadcast_to(leaf[0], leaf.shape))


@pytest.mark.parametrize("name", variants.VARIANTS)
def test_every_variant_in_the_grid_program_is_its_own_program(grid_run, name):
    """Run i of the grid program equals variant i's own lean program (variants.variant_config: the program
    `python -m pddpg_jax.run algo=.. noise=..` compiles) from the same key, to rtol 1e-5, after HORIZON = 6
    updates (6 env steps per env: each env's first episode ends at step 4 and its perturbation is redrawn; sigma
    adapted once, at update 4). Why 6: the two programs round differently (ddpg:none alone is bit for bit),
    and with PER a rounding difference can become another draw (priorities steer it), after which the runs
    part. Measured on a CPU, as the largest |grid - own| / (1e-6 + 1e-5 |own|) over the networks, optimiser states, buffer and
    priorities (the share of this tolerance used), after u updates: the DDPG runs stay at most 1.7e-2 up
    to u = 24, pddpg:none 3.4e-2, pddpg:adaptive 3.2e-2; pddpg:gaussian is at 9.4e-3 (u = 4), 5.5e-2 (5, 6),
    0.37 (8), 1.2 (15), pddpg:ou at 1.1e-2 (10), 0.25 (14), 1.4 (17). At 6 the worst run uses 5.5e-2 of it."""
    names, configs, init_keys, grid, _, states, metrics = grid_run
    i = names.index(name)
    single = pj.make_trainer(configs[name][0])
    state, m = jax.jit(lambda k: single.run_chunk(single.init(k)))(init_keys[i])
    assert int(state.updates) == HORIZON
    mine = grid.run_state(states, i)
    for part in ("agent", "normalizer", "episode_return", "episodes"):
        leaves_close(getattr(mine, part), getattr(state, part), rtol=1e-5, atol=1e-6)
    leaves_close(mine.env_state.obs, state.env_state.obs, rtol=1e-5, atol=1e-6)
    leaves_close(mine.replay.storage, state.replay.storage, rtol=1e-5, atol=1e-6)
    if configs[name][0].replay.prioritized:
        np.testing.assert_allclose(mine.replay.priorities.leaves, state.replay.priorities.leaves, rtol=1e-5, atol=1e-6)
    for k in m:
        np.testing.assert_allclose(metrics[k][i], m[k], rtol=1e-5, atol=1e-6, err_msg=f"{name} {k}")
    # The grid's other kinds' metrics read NaN for this run.
    for k in set(metrics) - set(m):
        assert np.all(np.isnan(metrics[k][i])), (name, k)


def test_each_run_holds_only_its_own_variants_noise_and_replay(grid_run):
    """The grid keeps each group's state apart, in the order of first appearance (none, gaussian, ou,
    adaptive; uniform, prioritized): perturbations for the two adaptive runs alone, OU processes for the two
    OU runs, priorities for the four PDDPG runs."""
    _, _, _, _, starts, _, _ = grid_run
    assert len(starts.noise) == 4 and len(starts.replay) == 2
    none, gaussian, ou, adaptive = starts.noise
    assert none == () and gaussian == () and ou.shape[0] == 2
    assert jax.tree.leaves(adaptive.perturbation)[0].shape[0] == 2
    uniform, prioritized = starts.replay
    assert not hasattr(uniform, "priorities") and uniform.size.shape == (4,)
    assert prioritized.priorities.leaves.shape[0] == 4

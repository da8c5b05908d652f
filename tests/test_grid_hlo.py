"""The paper grid's compiled chunk writes its buffers in place: no copy or select of a whole array.

Compiled on the CPU at a real buffer size (10^6 transitions: a group's priorities, slot indices and
storage are 16-32 MB), on the physics-free `fast` env so that only the loop's own arrays are large.
"""
import pathlib
import sys

import jax

sys.path.insert(0, str(pathlib.Path(__file__).parents[1] / "experiments"))
import paper  # noqa: E402
import profile_grid  # noqa: E402

TOY = ["env=fast", "env.episode_length=16", "train.num_envs=8", "train.updates_per_iteration=2", "train.batch_size=16",
       "replay.capacity=1000000", "agent.actor_hidden=[16,16]", "agent.critic_hidden=[16,16]",
       "train.num_eval_envs=2", "train.iterations_per_chunk=4", "train.total_steps=3200"]
MIN_BYTES = 10e6


def compiled_chunk(trainer, keys, hp) -> str:
    state = jax.eval_shape(trainer.init, keys, hp)
    return jax.jit(trainer.run_chunk, donate_argnums=0).lower(state).compile().as_text()


def test_the_grid_chunk_copies_and_selects_no_whole_array():
    configs = paper.variant_configs(TOY, list(paper.VARIANTS), seeds=1)
    hp, keys, _ = paper.program_inputs(configs, range(1))
    copies = profile_grid.large_copies(compiled_chunk(paper.grid_trainer(configs, range(1)), keys, hp), MIN_BYTES)
    assert copies == [], "\n".join(f"{op} {shape} {size / 1e6:.0f} MB: {where}" for op, shape, size, where in copies)


def test_a_cond_over_the_whole_state_is_found():
    """The check finds what the grid avoids: one variant's program vmapped over seeds, whose learning_starts
    cond (a predicate per run) becomes a select over the whole state."""
    configs = paper.variant_configs(TOY, ["pddpg:adaptive"], seeds=4)
    hp, keys, _ = paper.program_inputs(configs, range(4))
    single = paper.pj.make_trainer(configs["pddpg:adaptive"][0])
    vmapped = single._replace(init=jax.vmap(single.init), run_chunk=jax.vmap(single.run_chunk))
    copies = profile_grid.large_copies(compiled_chunk(vmapped, keys, hp), MIN_BYTES)
    assert any(op == "select" and "f32[4,1000448]" == shape for op, shape, _, _ in copies), copies

"""The fused learner inside the real training loop (lax.scan of iterations, lax.cond around the
updates, vmapped seeds): a few chunks train as the XLA update does.

Uniform replay: prioritized sampling turns float rounding into different sampled indices (an XLA
run with reward_scale 1 + 2e-7 moves 2e-3 away from the plain one within 26 updates), so only
uniform replay can be held to float tolerance over many updates; tests/test_fused.py compares
single updates with prioritized weights.
"""
import jax
import numpy as np

import pddpg_jax as pj
from pddpg_jax import agent
from pddpg_jax.experimental import fused
from helpers import small_config


def test_a_few_chunks_train_as_the_xla_update_does():
    cfg = small_config("none", prioritized=False)
    final = {}
    for impl, learner in (("xla", agent.learner), ("fused", fused.learner)):
        trainer = pj.make_trainer(cfg, learner=learner)
        state = jax.jit(jax.vmap(trainer.init))(jax.random.split(jax.random.PRNGKey(0), 2))
        run = jax.jit(jax.vmap(trainer.run_chunk))
        for _ in range(2):
            state, _ = run(state)
        final[impl] = state
    assert int(final["fused"].updates[0]) > 40  # updates were made, not only warm-up steps
    packed = final["fused"].agent
    assert isinstance(packed, fused.PackedAgent)  # kept in the kernels' layout between updates
    for got, want in zip(jax.tree.leaves(packed.agent_state()), jax.tree.leaves(final["xla"].agent)):
        scale = max(float(np.max(np.abs(want))), 1e-3)
        np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-4 * scale)

"""Sharding over 4 forced CPU devices, in a subprocess (the device count is fixed at JAX start-up)."""
import os
import subprocess
import sys

import jax
import numpy as np

import pddpg_jax as pj
from helpers import small_config
from pddpg_jax import checkpoint


def test_sharded_seeds_and_envs_equal_single_device_runs_and_checkpoints_restore_on_one_device(tmp_path):
    script = os.path.join(os.path.dirname(__file__), "sharding_check.py")
    proc = subprocess.run([sys.executable, script, str(tmp_path)], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "seeds: ok" in proc.stdout and "envs: ok" in proc.stdout and "saved: ok" in proc.stdout

    # Saved by a run sharded over 2 devices, restored here on 1.
    trainer = pj.make_trainer(small_config("adaptive", total_steps=160, iterations_per_chunk=10))
    abstract = jax.eval_shape(trainer.init, jax.random.PRNGKey(0))
    state, step, has_buffer = checkpoint.restore(checkpoint.manager(str(tmp_path), 1), abstract)
    assert step == 160 and has_buffer and len(state.env_state.obs.sharding.device_set) == 1
    np.testing.assert_array_equal(state.agent.actor["params"]["Dense_0"]["kernel"], np.load(tmp_path / "actor_kernel.npy"))

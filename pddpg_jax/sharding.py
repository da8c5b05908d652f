"""Spreading runs over devices with jax.sharding: independent seeds, or one agent's envs.

* Seeds: `train_seeds(cfg, keys)` vmaps `train` over the seed axis and shards that axis over the
  devices (a 1-D `Mesh` and a `NamedSharding`); seeds never talk, so nothing crosses devices.
* One agent: `shard_envs(trainer, mesh)` splits the env axis (env states, OU states, parameter
  perturbations) over the devices and keeps everything else replicated. The env step, the
  dominant cost, then runs in parallel; XLA gathers the new transitions into every device's copy
  of the replay buffer and every device computes the same updates, so no gradient averaging is
  needed and the run equals the single-device one up to float rounding.

Multi-host: call `jax.distributed.initialize()` first on every host (see docs/devices.md); the meshes
below then span `jax.devices()` of all hosts.
"""
from __future__ import annotations

from typing import Sequence

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec as P

from pddpg_jax.config import Config
from pddpg_jax.train import Trainer, make_trainer


def make_mesh(devices: Sequence | int | None = None, axis: str = "d") -> Mesh:
    """A 1-D mesh over `devices` (a list, a count of the first devices, or None for all)."""
    if devices is None or devices == 0:
        devices = jax.devices()
    elif isinstance(devices, int):
        if devices > len(jax.devices()):
            raise ValueError(f"run.devices={devices} but only {len(jax.devices())} devices are visible")
        devices = jax.devices()[:devices]
    return Mesh(np.asarray(devices), (axis,))


def train_seeds(cfg: Config, keys: jax.Array, devices=None, hparams=None):
    """jax.vmap(train) over len(keys) seeds, the seed axis sharded over the devices."""
    mesh = make_mesh(devices)
    n = mesh.devices.size
    if keys.shape[0] % n:
        raise ValueError(f"{keys.shape[0]} seeds do not split evenly over {n} devices")
    by_seed = NamedSharding(mesh, P(mesh.axis_names[0]))
    train = make_trainer(cfg).train
    args = (keys,) if hparams is None else (keys, hparams)
    fn = jax.jit(jax.vmap(train), in_shardings=by_seed, out_shardings=by_seed)
    return fn(*jax.device_put(args, by_seed))


def _env_axis_spec(state, num_envs: int, axis: str):
    """PartitionSpec per leaf: env-indexed leaves (env state, noise) split, the rest replicated."""
    def spec(path, leaf):
        top = getattr(path[0], "name", None)
        if top in ("env_state", "noise", "episode_return") and leaf.ndim and leaf.shape[0] == num_envs:
            return P(axis)
        return P()
    return jax.tree_util.tree_map_with_path(spec, state)


def shard_envs(trainer: Trainer, mesh: Mesh) -> tuple:
    """(init, run_chunk, place) with one agent's env axis split over `mesh`; `place` lays out a
    state from elsewhere (a restored checkpoint) the same way."""
    num_envs = trainer.config.train.num_envs
    axis = mesh.axis_names[0]
    if num_envs % mesh.devices.size:
        raise ValueError(f"train.num_envs={num_envs} does not split evenly over {mesh.devices.size} devices")
    abstract = jax.eval_shape(trainer.init, jax.random.PRNGKey(0))
    shardings = jax.tree.map(lambda s: NamedSharding(mesh, s), _env_axis_spec(abstract, num_envs, axis),
                             is_leaf=lambda x: isinstance(x, P))
    init = jax.jit(trainer.init, out_shardings=shardings)
    run_chunk = jax.jit(trainer.run_chunk, in_shardings=(shardings,), out_shardings=(shardings, None),
                        donate_argnums=0)
    return init, run_chunk, lambda state: jax.device_put(state, shardings)

"""Orbax save/restore of the whole training state, the replay buffer as an item of its own.

Orbax writes each step into a temporary directory and renames it when complete, so a process
killed mid-save leaves the previous checkpoints intact; unfinished directories are ignored.
Which checkpoints keep the buffer (BUFFER_MODES): all, only the newest ("last": resume is still
exact, since it starts from the newest, whose buffer is dropped from the older ones only after the
newest is complete), or none (resume then refills the buffer and is no longer exact).
"""
from __future__ import annotations

import os
import shutil

import jax
import jax.numpy as jnp
import orbax.checkpoint as ocp


def manager(directory: str, keep: int) -> ocp.CheckpointManager:
    options = ocp.CheckpointManagerOptions(max_to_keep=keep, create=True, enable_async_checkpointing=False)
    return ocp.CheckpointManager(os.path.abspath(directory), options=options)


def _split(state, with_buffer: bool):
    """The buffer is saved as its own item so it can be left out."""
    return {"state": state.replace(replay=None), **({"replay": state.replay} if with_buffer else {})}


def _to_arrays(tree) -> dict:
    """Leaves by position, without the zero-size ones (MJX data has some; orbax refuses them)."""
    return {f"{i:05d}": x for i, x in enumerate(jax.tree.leaves(tree)) if x.size}


def _from_arrays(abstract, arrays: dict):
    leaves, treedef = jax.tree.flatten(abstract)
    return jax.tree.unflatten(treedef, [arrays[f"{i:05d}"] if a.size else jnp.zeros(a.shape, a.dtype)
                                        for i, a in enumerate(leaves)])


BUFFER_MODES = ("all", "last", "none")


def save(mgr: ocp.CheckpointManager, step: int, state, buffer: str = "all") -> None:
    """Saves `state` as checkpoint `step`, with the replay buffer per `buffer` (BUFFER_MODES)."""
    if buffer not in BUFFER_MODES:
        raise ValueError(f"buffer={buffer!r} is not valid; valid: {', '.join(BUFFER_MODES)}")
    items = {k: _to_arrays(v) for k, v in _split(state, buffer != "none").items()}
    mgr.save(step, args=ocp.args.Composite(**{k: ocp.args.StandardSave(v) for k, v in items.items()}))
    mgr.wait_until_finished()
    if buffer == "last":
        for older in mgr.all_steps():
            if older != step:
                shutil.rmtree(os.path.join(str(mgr.directory), str(older), "replay"), ignore_errors=True)


def buffer_bytes(state) -> int:
    return sum(x.nbytes for x in jax.tree.leaves(state.replay))


def restore(mgr: ocp.CheckpointManager, abstract_state, step: int | None = None):
    """Restores into the structure of `abstract_state` (jax.eval_shape of trainer.init). If the
    checkpoint holds no buffer, the returned state keeps abstract_state.replay (to be filled by
    the caller with a fresh buffer) and `has_buffer` is False."""
    step = mgr.latest_step() if step is None else step
    if step is None:
        raise FileNotFoundError(f"no checkpoint in {mgr.directory}")
    has_buffer = os.path.isdir(os.path.join(str(mgr.directory), str(step), "replay"))
    wanted = _split(abstract_state, has_buffer)
    # Restore onto this process's first device, whatever the saving run's topology was (a run
    # sharded over several GPUs can be evaluated on one); callers re-shard if they need to.
    device = jax.sharding.SingleDeviceSharding(jax.local_devices()[0])
    target = lambda tree: {k: jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=device) for k, x in _to_arrays(tree).items()}
    restored = mgr.restore(step, args=ocp.args.Composite(
        **{k: ocp.args.StandardRestore(target(v)) for k, v in wanted.items()}))
    restored = {k: _from_arrays(wanted[k], restored[k]) for k in wanted}
    state = restored["state"].replace(replay=restored["replay"] if has_buffer else abstract_state.replay)
    return state, step, has_buffer

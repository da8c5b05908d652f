"""Orbax save/restore of the whole training state (optionally without the replay buffer).

Orbax writes each step into a temporary directory and renames it when complete, so a process
killed mid-save leaves the previous checkpoints intact; unfinished directories are ignored.
"""
from __future__ import annotations

import os

import jax
import numpy as np
import orbax.checkpoint as ocp


def manager(directory: str, keep: int) -> ocp.CheckpointManager:
    options = ocp.CheckpointManagerOptions(max_to_keep=keep, create=True, enable_async_checkpointing=False)
    return ocp.CheckpointManager(os.path.abspath(directory), options=options)


def _split(state, with_buffer: bool):
    """The buffer is saved as its own item so it can be left out."""
    return {"state": state.replace(replay=None), **({"replay": state.replay} if with_buffer else {})}


def save(mgr: ocp.CheckpointManager, step: int, state, with_buffer: bool) -> None:
    items = _split(state, with_buffer)
    mgr.save(step, args=ocp.args.Composite(**{k: ocp.args.StandardSave(v) for k, v in items.items()}))
    mgr.wait_until_finished()


def buffer_bytes(state) -> int:
    return sum(np.asarray(x).nbytes if not hasattr(x, "nbytes") else x.nbytes for x in jax.tree.leaves(state.replay))


def restore(mgr: ocp.CheckpointManager, abstract_state, step: int | None = None):
    """Restores into the structure of `abstract_state` (jax.eval_shape of trainer.init). If the
    checkpoint holds no buffer, the returned state keeps abstract_state.replay (to be filled by
    the caller with a fresh buffer) and `has_buffer` is False."""
    step = mgr.latest_step() if step is None else step
    if step is None:
        raise FileNotFoundError(f"no checkpoint in {mgr.directory}")
    saved = set(mgr.item_metadata(step).keys()) if mgr.item_metadata(step) is not None else {"state"}
    has_buffer = "replay" in saved
    wanted = _split(abstract_state, has_buffer)
    restored = mgr.restore(step, args=ocp.args.Composite(**{k: ocp.args.StandardRestore(v) for k, v in wanted.items()}))
    state = restored["state"].replace(replay=restored["replay"] if has_buffer else abstract_state.replay)
    return state, step, has_buffer

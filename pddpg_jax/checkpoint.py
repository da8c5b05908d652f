"""Orbax save/restore of the whole training state, the replay buffer as an item of its own.

Orbax writes each step into a temporary directory and renames it when complete, so a process
killed mid-save leaves the previous checkpoints intact; unfinished directories are ignored.
Which checkpoints keep the buffer (BUFFER_MODES): all, only the newest ("last": resume is still
exact, since it starts from the newest, whose buffer is dropped from the older ones only after the
newest is complete), or none (resume then refills the buffer and is no longer exact).

Each checkpoint also holds its "format": FORMAT_VERSION and the layout of the training state it
holds (`layout`: its fields, shapes and dtypes), so that one written by another version of the code
is named as such instead of failing somewhere inside orbax. A checkpoint that cannot be read
(damaged files, another layout) raises `Unreadable`, one line; `restore_newest_intact` falls back
to older checkpoints.

A checkpoint holds the agent as flax trees (agent.AgentState), whatever a run's learner keeps: save and
restore take the run's learner (trainer.learner; None: the core's, whose state that is already), so
runs of any two learners read each other's checkpoints.
"""
from __future__ import annotations

import contextlib
import gc
import glob
import hashlib
import io
import logging
import os
import re
import shutil
import time

import jax
import jax.numpy as jnp
import orbax.checkpoint as ocp


def manager(directory: str, keep: int) -> ocp.CheckpointManager:
    options = ocp.CheckpointManagerOptions(max_to_keep=keep, create=True, enable_async_checkpointing=False)
    return ocp.CheckpointManager(os.path.abspath(directory), options=options)


def _portable(state, learner):
    """The state as a checkpoint holds it: the agent as flax trees (agent.AgentState), whatever
    `learner` keeps. (A state with no agent, e.g. a buffer's alone, is held as it is.)"""
    if learner is None or not hasattr(state, "agent"):
        return state
    return state.replace(agent=learner.agent_state(state.agent))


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


# The files of a checkpoint: items "state", "replay" (optional) and "format", arrays by leaf position.
# Checkpoints without a "format" item are version 0 (written before versions were stored).
FORMAT_VERSION = 1


class Unreadable(Exception):
    """A checkpoint that cannot be restored; str() says why in one line."""


class WriteFailed(OSError):
    """A checkpoint could not be written (a full disk, a failed write); str() says which and why in one
    line. Nothing of it is left, so the previous checkpoints stay the newest."""


@contextlib.contextmanager
def _orbax_quiet():
    """Holds back what orbax's worker threads print when one of their reads or writes fails: the same
    failure many times over (absl errors with tracebacks, asyncio's "Event loop is closed", "Future
    exception was never retrieved"). The caller says it once, in one line."""
    # Loggers, not only stderr: a handler made before (logging.basicConfig's) holds the stream it was given,
    # and orbax's threads may drop a failed task (asyncio: "Task exception was never retrieved") before the
    # caller's except clause runs.
    loggers = [logging.getLogger(name) for name in ("absl", "asyncio")]
    levels = [logger.level for logger in loggers]
    for logger in loggers:
        logger.setLevel(logging.CRITICAL)
    failed = True
    try:
        with contextlib.redirect_stderr(io.StringIO()):
            yield
        failed = False
    finally:
        for logger, level in zip(loggers, levels):
            if not (failed and logger.name == "asyncio"):  # abandoned tasks complain up to the exit (_settle)
                logger.setLevel(level)


def _settle(mgr) -> None:
    """After a failure: lets orbax's threads still at work end while _orbax_quiet holds back their complaints."""
    with contextlib.suppress(Exception):
        mgr.wait_until_finished()
    time.sleep(0.2)
    gc.collect()
    # The abandoned futures complain ("Future exception was never retrieved") whenever they are
    # collected, up to the exit: the caller's one line has said it already.
    logging.getLogger("asyncio").setLevel(logging.CRITICAL)


def layout(state) -> str:
    """A short name for the structure of a training state (its fields, shapes and dtypes): a checkpoint
    restores only into a state of its own layout."""
    leaves = jax.tree_util.tree_flatten_with_path(state)[0]
    text = ";".join(f"{jax.tree_util.keystr(path)}:{x.dtype}{list(x.shape)}" for path, x in leaves)
    return hashlib.sha256(text.encode()).hexdigest()[:8]


def save(mgr: ocp.CheckpointManager, step: int, state, buffer: str = "all", learner=None) -> None:
    """Saves `state` as checkpoint `step`, with the replay buffer per `buffer` (BUFFER_MODES); `learner`:
    the run's (agent.Learner), whose agent_state gives the agent as flax trees (None: it is already)."""
    if buffer not in BUFFER_MODES:
        raise ValueError(f"buffer={buffer!r} is not valid; valid: {', '.join(BUFFER_MODES)}")
    state = _portable(state, learner)
    items = {k: ocp.args.StandardSave(_to_arrays(v)) for k, v in _split(state, buffer != "none").items()}
    items["format"] = ocp.args.JsonSave({"version": FORMAT_VERSION, "layout": layout(state)})
    try:
        with _orbax_quiet():
            try:
                mgr.save(step, args=ocp.args.Composite(**items))
                mgr.wait_until_finished()
            except Exception:
                _settle(mgr)
                raise
    except Exception as e:
        # Orbax renames a checkpoint into place only when complete: what is left is its temporary directory.
        for unfinished in glob.glob(os.path.join(str(mgr.directory), f"{step}.orbax-checkpoint-tmp*")):
            shutil.rmtree(unfinished, ignore_errors=True)
        raise WriteFailed(f"checkpoint {step:,} could not be written ({_why(e, str(mgr.directory))})") from None
    if buffer == "last":
        for older in mgr.all_steps():
            if older != step:
                shutil.rmtree(os.path.join(str(mgr.directory), str(older), "replay"), ignore_errors=True)


def buffer_bytes(state) -> int:
    return sum(x.nbytes for x in jax.tree.leaves(state.replay))


def _why(error: BaseException, directory: str) -> str:
    """One line from what orbax or TensorStore raised: the innermost cause, its file named relative to
    the checkpoint, without TensorStore's specs and source locations."""
    while error.__cause__ is not None:
        error = error.__cause__
    text = " ".join((str(error).strip().splitlines() or [""])[0].split())
    text = re.split(r" \[(?:source locations|tensorstore_spec|os_error_code)| See full TensorStore", text)[0]
    files = re.findall(r'local file "([^"]+)"', text)
    if files:  # 'OUT_OF_RANGE: Error reading ... local file "/.../state/d/ab12": Requested byte range ...'
        code = text.split(":", 1)[0]
        text = f"{code}: {os.path.relpath(files[-1], directory)}: {text.rsplit(': ', 1)[-1]}"
    else:
        text = f"{type(error).__name__}: {text}"
    return text if len(text) <= 200 else text[:197] + "..."


def _check_format(mgr: ocp.CheckpointManager, step: int, abstract_state) -> int:
    """The checkpoint's format version (0: none stored); Unreadable if it holds another format or layout."""
    if not os.path.isdir(os.path.join(str(mgr.directory), str(step), "format")):
        return 0
    stored = mgr.restore(step, args=ocp.args.Composite(format=ocp.args.JsonRestore()))["format"]
    version, stored_layout = stored.get("version"), stored.get("layout")
    if version != FORMAT_VERSION or stored_layout != layout(abstract_state):
        raise Unreadable(f"it was written as checkpoint format {version}, training-state layout {stored_layout}; "
                         f"this pddpg_jax reads format {FORMAT_VERSION}, layout {layout(abstract_state)}: "
                         "read it with the version of pddpg_jax that wrote it")
    return version


def restore(mgr: ocp.CheckpointManager, abstract_state, step: int | None = None, learner=None):
    """Restores into the structure of `abstract_state` (jax.eval_shape of trainer.init), the agent as
    `learner` keeps it (the run's agent.Learner; None: as flax trees). If the checkpoint holds no buffer,
    the returned state keeps abstract_state.replay (to be filled by the caller with a fresh buffer) and
    `has_buffer` is False. A checkpoint that cannot be read (damaged, or of another format or layout)
    raises Unreadable."""
    step = mgr.latest_step() if step is None else step
    if step is None:
        raise FileNotFoundError(f"no checkpoint in {mgr.directory}")
    directory = os.path.join(str(mgr.directory), str(step))
    # When one read of a damaged checkpoint fails, orbax closes its event loop while the other reads
    # still run, and each of those prints "Event loop is closed" with a traceback: held back here.
    version = None
    portable = jax.eval_shape(lambda s: _portable(s, learner), abstract_state)
    with _orbax_quiet():
        try:
            version = _check_format(mgr, step, portable)
            state, step, has_buffer = _restore(mgr, portable, step)
        except Unreadable:
            raise
        except Exception as e:
            _settle(mgr)
            why = _why(e, directory)
            if version == 0:
                why += f"; format version 0: written before checkpoints stored their format (now {FORMAT_VERSION})"
            raise Unreadable(why) from None
    if learner is not None and hasattr(state, "agent"):
        state = state.replace(agent=learner.from_agent_state(state.agent))
    return state.replace(replay=state.replay if has_buffer else abstract_state.replay), step, has_buffer


def restore_newest_intact(mgr: ocp.CheckpointManager, abstract_state, learner=None):
    """(state, step, has_buffer, unreadable) of the newest checkpoint that can be read; `unreadable`
    lists the newer ones that cannot, as (step, why). NoIntactCheckpoint if none can be read (or none exists)."""
    unreadable = []
    for step in sorted(mgr.all_steps(), reverse=True):
        try:
            return (*restore(mgr, abstract_state, step, learner), unreadable)
        except Unreadable as e:
            unreadable.append((step, str(e)))
    raise NoIntactCheckpoint(unreadable)


class NoIntactCheckpoint(Exception):
    """No checkpoint can be read; .unreadable lists each as (step, why), newest first."""

    def __init__(self, unreadable: list[tuple[int, str]]):
        super().__init__(f"{len(unreadable)} checkpoints, none readable")
        self.unreadable = unreadable


def _restore(mgr: ocp.CheckpointManager, abstract_state, step: int):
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

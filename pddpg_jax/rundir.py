"""A run directory: its layout, its saved config, and restoring or resuming a run from it.

    runs/<env>-<algo>-<noise>-<timestamp>/     (or run.dir=...)
      config.yaml            the resolved config the run started with, and the config groups chosen
      sessions.jsonl         one line per process that trained it: start (UTC), device, JAX, commit
      metrics.jsonl, .csv    one row per chunk (metrics_log.py)
      tensorboard/           the same scalars for TensorBoard
      checkpoints/<step>/    orbax checkpoints of the whole training state (checkpoint.py)
      learning_curve.png     plot.py
      .lock                  held (flock) by the run using the directory, with its pid

Only `run.*` options (how to run, not what) may change when a run is resumed.
"""
from __future__ import annotations

import contextlib
import fcntl
import json
import os
import shutil
import sys
import tempfile

import yaml

from pddpg_jax import provenance  # checkpoint (orbax: a second of imports) where a checkpoint is read or written
from pddpg_jax.config import Config, ConfigError, config_of_run

CONFIG = "config.yaml"
METRICS = "metrics.jsonl"
SESSIONS = "sessions.jsonl"
CHECKPOINTS = "checkpoints"
LOCK = ".lock"
# Knobs since removed, with the values that meant what the code now does: an older run directory's
# config holding one of them reads as if it had never been there; any other value is refused.
RETIRED = {("agent", "update_impl"): ("auto", "xla"), ("agent", "flat_optimizer"): (False,),
           ("train", "unroll_updates"): (False,), ("noise", "copy_refresh_updates"): (0,),
           ("train", "variants_as_data"): (False,)}  # a run alone; a grid now traces each variant's own code


class RunDirError(Exception):
    """A run directory that cannot be used (exists, unwritable): one line, and the exit code."""

    def __init__(self, message: str, code: int):
        super().__init__(message)
        self.code = code


def default_path(cfg: Config, now: str) -> str:
    algo = "pddpg" if cfg.replay.prioritized else "ddpg"
    env = str(cfg.env.name).replace("/", "-")  # dmc/cheetah_run: one directory, not two
    return os.path.join("runs", f"{env}-{algo}-{cfg.noise.kind}-{now}")


def refuse_if_used(path: str) -> None:
    """A new run must not write into someone's directory: a non-empty one is refused (exit 2)."""
    if os.path.isdir(path) and set(os.listdir(path)) - {LOCK}:
        raise RunDirError(f"run directory {path!r} exists and is not empty; "
                          f"resume it with resume={path} or choose run.dir=...", 2)


def why_unwritable(path: str) -> str | None:
    """Why a run directory could not be made or written at `path` (one line), or None. Tries for real
    (a temporary directory made and removed in the nearest existing parent): permissions alone say
    nothing to root, or on a read-only or virtual filesystem."""
    parent = os.path.abspath(path)
    while not os.path.exists(parent):
        parent = os.path.dirname(parent)
    if not os.path.isdir(parent):
        return f"{parent} is not a directory"
    try:
        os.rmdir(tempfile.mkdtemp(dir=parent, prefix=".pddpg-write-check-"))
    except OSError as e:
        return e.strerror or str(e)
    return None


def check_usable(path: str, new: bool) -> None:
    """Before anything is built (seconds to minutes): a new run's directory must be unused, and every
    run's directory writable; else one RunDirError line, exit 2."""
    if new:
        refuse_if_used(path)
    problem = why_unwritable(path)
    if problem:
        raise RunDirError(f"cannot write run directory {path!r}: {problem}; choose run.dir=...", 2)


def create(path: str, resolved: dict):
    """Makes a new run directory holding the resolved config and returns its lock (see `lock`);
    refuses a non-empty one and says so in one line if it cannot be written (exit 2)."""
    refuse_if_used(path)  # before anything is written into someone's directory
    try:
        os.makedirs(path, exist_ok=True)
        held = lock(path)
        try:
            refuse_if_used(path)  # again under the lock: another run may have started here meanwhile
            with open(os.path.join(path, CONFIG), "w") as f:
                yaml.safe_dump({**resolved, "resume": None, "run": {**resolved.get("run", {}), "dir": path}},
                               f, sort_keys=False)
            record_session(path)
        except BaseException:
            held.release()
            raise
        return held
    except OSError as e:
        raise RunDirError(f"cannot write run directory {path!r}: {e.strerror or e}; choose run.dir=...", 2) from None


# What a run writes into its directory (besides checkpoints/<step>.damaged, which only resume makes).
LAYOUT = (CONFIG, SESSIONS, METRICS, "metrics.csv", "tensorboard", CHECKPOINTS, "learning_curve.png", LOCK)


def remove_unstarted(path: str, made: bool) -> None:
    """Removes what a new run wrote into `path` before its first chunk ended (a stop while starting), so
    that the same run.dir is accepted again: the whole directory if this run made it, else (it was
    empty, or held a stale .lock) the names of LAYOUT only."""
    if made:
        shutil.rmtree(path, ignore_errors=True)
        return
    for name in LAYOUT:
        target = os.path.join(path, name)
        if os.path.isdir(target):
            shutil.rmtree(target, ignore_errors=True)
        else:
            with contextlib.suppress(FileNotFoundError):
                os.remove(target)


def record_session(path: str) -> None:
    """Appends this process's session (provenance.session: start, device, JAX, commit) to the run's
    sessions.jsonl: a new run records one, each resume another."""
    with open(os.path.join(path, SESSIONS), "a") as f:
        f.write(json.dumps(provenance.session()) + "\n")


def sessions(path: str) -> list[dict]:
    """The run's recorded sessions, oldest first ([] for a run from before sessions were recorded); a
    line torn by a killed process is skipped."""
    try:
        with open(os.path.join(path, SESSIONS)) as f:
            lines = [line for line in f if line.strip()]
    except FileNotFoundError:
        return []
    out = []
    for line in lines:
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return out


class Lock:
    """A run directory's .lock, held (flock) by the run using the directory, with its pid. release()
    removes the file: a .lock that stays behind is stale (its process was killed with kill -9 or
    lost power) and harmless, since the lock died with its process and the next run takes it."""

    def __init__(self, path: str, file):
        self.path, self.file = path, file

    def release(self) -> None:
        if self.file.closed:
            return
        with contextlib.suppress(OSError):
            os.unlink(self.path)  # before the unlock: no other run can take this file's lock meanwhile
        self.file.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.release()


def lock(path: str) -> Lock:
    """Takes the run directory's lock until release() (or the process ends), so that two runs never
    write one directory; refuses (exit 2) while another process holds it."""
    file = os.path.join(path, LOCK)
    while True:
        f = open(file, "a+")
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            f.seek(0)
            holder = f.read().strip() or "?"
            f.close()
            raise RunDirError(f"run directory {path!r} is in use by another run (pid {holder}); "
                              "wait for it to end, or choose run.dir=...", 2) from None
        if _same_file(f, file):
            break
        f.close()  # its holder removed that .lock just before letting go: take the new one
    f.truncate(0)
    f.write(f"{os.getpid()}\n")
    f.flush()
    return Lock(file, f)


def _same_file(f, path: str) -> bool:
    try:
        return os.stat(path).st_ino == os.fstat(f.fileno()).st_ino
    except FileNotFoundError:
        return False


def saved_config(path: str) -> dict:
    """The resolved config a run directory was started with (its config.yaml). FileNotFoundError if it has
    none; a RunDirError (exit 2) naming the file and the place if it does not parse as a config."""
    file = os.path.join(path, CONFIG)
    if not os.path.isfile(file):
        raise FileNotFoundError(f"{path!r} is not a run directory (no {CONFIG})")
    try:
        with open(file) as f:
            saved = yaml.safe_load(f)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f", line {mark.line + 1}" if mark is not None else ""
        raise RunDirError(f"{file} is damaged: not valid YAML ({getattr(e, 'problem', None) or 'unreadable'}{where})",
                          2) from None
    except (OSError, UnicodeDecodeError) as e:
        raise RunDirError(f"{file} cannot be read ({getattr(e, 'strerror', None) or e})", 2) from None
    if not isinstance(saved, dict):
        raise RunDirError(f"{file} is damaged: it holds {type(saved).__name__}, not a run's config", 2)
    for (section, key), kept in RETIRED.items():
        values = saved.get(section)
        if isinstance(values, dict) and key in values:
            if values[key] not in kept:
                raise RunDirError(f"{file} was written with {section}.{key}={values[key]!r}, which this pddpg_jax no "
                                  "longer has: read it with the version that wrote it", 2)
            saved = {**saved, section: {k: v for k, v in values.items() if k != key}}
    return saved


def checkpoints(path: str, keep: int = 10**9):
    from pddpg_jax import checkpoint
    return checkpoint.manager(os.path.join(path, CHECKPOINTS), keep)


def rows(path: str) -> list[dict]:
    from pddpg_jax.metrics_log import read_jsonl
    return read_jsonl(os.path.join(path, METRICS))


def unreadable_line(step: int, why: str) -> str:
    return f"checkpoint {step:,} cannot be read ({why})"


def no_intact_message(path: str, unreadable: list[tuple[int, str]]) -> str:
    """The one line for a run none of whose checkpoints can be read, saying how to start over."""
    if not unreadable:
        return f"{path!r} has no checkpoint yet"
    step, why = unreadable[0]
    older = len(unreadable) - 1
    nor = f", nor can the {older} older one{'s' if older > 1 else ''}" if older else ""
    return (f"no checkpoint of {path!r} can be read: {unreadable_line(step, why)}{nor}; to start the run over, "
            f"move {os.path.join(path, CHECKPOINTS)} aside and run: python -m pddpg_jax.run resume={path}")


def newest_intact(path: str, mgr, abstract_state, move_aside: bool = False):
    """checkpoint.restore_newest_intact for a run directory: one line (stderr) per newer checkpoint that
    cannot be read (with move_aside, which resume uses, that one is renamed: see set_aside), and a
    RunDirError (exit 2) saying how to start over if none can be read."""
    from pddpg_jax import checkpoint
    try:
        state, step, has_buffer, unreadable = checkpoint.restore_newest_intact(mgr, abstract_state)
    except checkpoint.NoIntactCheckpoint as e:
        raise RunDirError(no_intact_message(path, e.unreadable), 2) from None
    for bad, why in unreadable:
        kept = f"; kept as {set_aside(path, bad)}" if move_aside else ""
        print(f"{unreadable_line(bad, why)}; using checkpoint {step:,}, the newest intact one{kept}",
              file=sys.stderr, flush=True)
    return state, step, has_buffer, unreadable


def restore(path: str, step: int | None = None):
    """(config, trainer, state, step) of a run directory's newest intact (or the given) checkpoint."""
    import jax
    from pddpg_jax import checkpoint
    from pddpg_jax.train import make_trainer

    cfg = config_of_run(saved_config(path))
    trainer = make_trainer(cfg)
    mgr = checkpoints(path)
    if step is not None and step not in mgr.all_steps():
        raise FileNotFoundError(f"no checkpoint at step {step} in {path!r}; available: {sorted(mgr.all_steps())}")
    abstract = jax.eval_shape(trainer.init, jax.random.PRNGKey(cfg.seed))
    if step is None:
        state, step, _, _ = newest_intact(path, mgr, abstract)
        return cfg, trainer, state, step
    try:
        state, step, _ = checkpoint.restore(mgr, abstract, step)
    except checkpoint.Unreadable as e:
        raise RunDirError(f"{unreadable_line(step, str(e))}; available: {sorted(mgr.all_steps())}", 2) from None
    return cfg, trainer, state, step


def restore_or_exit(path: str, step: int | None = None):
    """restore() for the command-line tools: a missing run or step, or no checkpoint that can be read,
    is one line and exit 2."""
    try:
        return restore(path, step)
    except (FileNotFoundError, RunDirError, ConfigError) as e:  # ConfigError: a config.yaml edited into nonsense
        print(f"error: {e}", file=sys.stderr)
        raise SystemExit(2) from None


def set_aside(path: str, step: int) -> str:
    """Renames a checkpoint that cannot be read to checkpoints/<step>.damaged (kept for a look; orbax
    ignores it), so that the resumed run can save that step again; returns the new name."""
    source = os.path.join(path, CHECKPOINTS, str(step))
    target, n = f"{source}.damaged", 1
    while os.path.exists(target):
        target, n = f"{source}.damaged{n}", n + 1
    os.rename(source, target)
    return os.path.relpath(target, path)

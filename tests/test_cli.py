"""The command line as a user drives it: subprocesses, exit codes, files, signals, resume."""
import os
import signal
import subprocess
import sys
import time

import jax
import numpy as np
import pytest

from pddpg_jax import rundir, runner
from pddpg_jax.commands import run
from pddpg_jax.metrics_log import read_jsonl

# A run of 30 chunks x 400 env steps on the physics-free `fast` env: seconds on a CPU.
TINY = ["env=fast", "noise=adaptive", "train.total_steps=12000", "train.num_envs=8", "train.iterations_per_chunk=50",
        "train.learning_starts=100", "train.batch_size=32", "replay.capacity=4096", "agent.actor_hidden=[16]",
        "agent.critic_hidden=[16]", "train.num_eval_envs=2", "train.eval_every_chunks=5", "run.checkpoint_every=2000",
        "run.keep_checkpoints=2", "run.quiet=true"]


def cli(*args, cwd=None, module="pddpg_jax.run", timeout=300):
    return subprocess.run([sys.executable, "-m", module, *args], capture_output=True, text=True, cwd=cwd, timeout=timeout)


def start(*args, cwd=None, stdout=subprocess.PIPE):
    return subprocess.Popen([sys.executable, "-m", "pddpg_jax.run", *args], stdout=stdout, stderr=subprocess.PIPE,
                            text=True, cwd=cwd, env={**os.environ, "PYTHONUNBUFFERED": "1"})


def wait_for(predicate, timeout=240):
    t0 = time.time()
    while not predicate():
        assert time.time() - t0 < timeout, "timed out waiting"
        time.sleep(0.05)


def final_state(run_dir):
    _, _, state, step = rundir.restore(str(run_dir))
    return state, step


def comparable(rows):
    return [{k: v for k, v in r.items() if k not in ("wall_time", "env_steps_per_s")} for r in rows]


@pytest.fixture(scope="module")
def full_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("full") / "run"
    proc = cli(*TINY, f"run.dir={d}")
    assert proc.returncode == 0, proc.stderr
    return d, proc


def test_end_to_end_writes_config_metrics_checkpoints_tensorboard_and_plot(full_run):
    d, proc = full_run
    assert "done: 12,000 env steps" in proc.stdout
    for name in ("config.yaml", "metrics.jsonl", "metrics.csv", "learning_curve.png"):
        assert (d / name).is_file(), name
    assert any((d / "tensorboard").iterdir())
    rows = read_jsonl(str(d / "metrics.jsonl"))
    assert [r["env_steps"] for r in rows] == list(range(400, 12001, 400))
    assert sum(r["eval_return"] is not None for r in rows) == 6
    for key in ("train_return", "overall_reward", "reward_history", "critic_loss", "actor_loss", "td_abs", "beta",
                "param_noise_sigma", "param_noise_distance", "env_steps_per_s"):
        assert rows[-1][key] is not None, key
    steps = sorted(int(p.name) for p in (d / "checkpoints").iterdir() if p.name.isdigit())
    assert steps[-1] == 12000 and len(steps) == 2  # keep_checkpoints=2
    # run.save_buffer=last (the default): only the newest checkpoint holds the replay buffer.
    assert [(d / "checkpoints" / str(s) / "replay").is_dir() for s in steps] == [False, True]
    assert (d / "metrics.csv").read_text().count("\n") == 31
    assert not (d / ".lock").exists()


def test_a_seed_gives_the_same_run_from_the_cli_and_from_make_train(full_run):
    import pddpg_jax as pj
    d, _ = full_run
    cfg, _, cli_state, _ = rundir.restore(str(d))
    state, metrics = jax.jit(pj.make_train(cfg))(jax.random.PRNGKey(cfg.seed))
    for x, y in zip(jax.tree.leaves(cli_state.agent), jax.tree.leaves(state.agent)):
        np.testing.assert_allclose(x, y, rtol=1e-5, atol=1e-6)
    cli_evals = [r["eval_return"] for r in read_jsonl(str(d / "metrics.jsonl")) if r["eval_return"] is not None]
    evals = np.asarray(metrics["eval_return"])
    np.testing.assert_allclose(cli_evals, evals[~np.isnan(evals)], rtol=1e-5)


def test_evaluate_a_saved_run(full_run):
    d, _ = full_run
    proc = cli(str(d), module="pddpg_jax.evaluate")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("fast checkpoint 12,000: eval return")
    missing = cli(str(d), "--step", "7", module="pddpg_jax.evaluate")
    assert missing.returncode == 2 and "no checkpoint at step 7" in missing.stderr


# Bad input (options, run directories, resume, every command and script): tests/test_bad_inputs.py's table.


def test_help_and_print_config_do_not_train(tmp_path):
    import dataclasses
    from pddpg_jax.cli_config import RunOptions
    from pddpg_jax.config import SECTIONS
    h = cli("--help", cwd=tmp_path)
    assert h.returncode == 0 and "noise=adaptive|gaussian|none|ou" in h.stdout and "preset=mjx|paper" in h.stdout
    for section, cls in {**SECTIONS, "run": RunOptions}.items():  # every option, with its default
        for f in dataclasses.fields(cls):
            assert f"  {section}.{f.name}=" in h.stdout, f"{section}.{f.name}"
    p = cli("env=hopper", "algo=ddpg", "replay.capacity=5000", "env.solver_iterations=1", "--print-config", cwd=tmp_path)
    assert p.returncode == 0 and "name: hopper" in p.stdout and "prioritized: false" in p.stdout and "capacity: 5000" in p.stdout
    assert "solver_iterations: 1" in p.stdout, p.stderr
    assert not list(tmp_path.iterdir())


def test_list_envs_prints_the_registry_one_name_a_line(tmp_path):
    from pddpg_jax import env_registry
    proc = cli("--list-envs", cwd=tmp_path)
    assert proc.returncode == 0 and "Traceback" not in proc.stderr, proc.stderr
    assert proc.stdout.splitlines() == list(env_registry.names())
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("flag", ["--list-envs", "--help"])
def test_a_listing_read_by_a_pipe_that_closes_early_is_no_error(flag):
    proc = subprocess.run(f"{sys.executable} -m pddpg_jax.run {flag} | head -1; exit ${{PIPESTATUS[0]}}", shell=True,
                          executable="/bin/bash", capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr


def test_existing_run_dir_is_not_overwritten(full_run):
    d, _ = full_run
    before = (d / "metrics.jsonl").read_text()
    proc = cli(*TINY, f"run.dir={d}")
    assert proc.returncode == 2 and "exists and is not empty" in proc.stderr
    assert (d / "metrics.jsonl").read_text() == before


def test_a_run_directory_is_locked_while_a_run_uses_it(tmp_path):
    held = rundir.lock(str(tmp_path))
    with pytest.raises(rundir.RunDirError, match=rf"is in use by another run \(pid {os.getpid()}\)"):
        rundir.lock(str(tmp_path))
    held.release()
    assert not (tmp_path / ".lock").exists()  # released: gone, and free again
    (tmp_path / ".lock").write_text("12345\n")  # stale: left by a process killed with kill -9
    rundir.lock(str(tmp_path)).release()


def test_a_second_run_or_resume_of_a_directory_in_use_is_refused(tmp_path):
    d = tmp_path / "run"
    long_run = [a for a in TINY if not a.startswith("train.total_steps=")] + ["train.total_steps=4000000"]
    proc = start(*long_run, f"run.dir={d}")
    try:
        wait_for(lambda: len(read_jsonl(str(d / "metrics.jsonl"))) >= 1)
        resumed = cli(f"resume={d}")
        assert resumed.returncode == 2 and f"is in use by another run (pid {proc.pid})" in resumed.stderr, resumed.stderr
        assert "Traceback" not in resumed.stderr
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.communicate(timeout=120)
    assert proc.returncode == 143  # the first run went on and stopped with its checkpoint (128 + SIGTERM)


class Built(Exception):
    """Raised by a trainer hook: the run got as far as building its trainer."""


def stop_when_built(trainer):
    raise Built


@pytest.mark.parametrize("where, why", [("/proc/pddpg_cannot_write_here", "No such file or directory"),
                                        ("{file}/run", "is not a directory")])
def test_an_unwritable_run_dir_is_refused_before_anything_is_built(tmp_path, capsys, where, why):
    (tmp_path / "file").write_text("")
    d = where.format(file=tmp_path / "file")
    assert run.main([*TINY, f"run.dir={d}"], trainer_hook=stop_when_built) == 2  # no Built: refused before
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"error: cannot write run directory {d!r}: ") and why in err and len(err.splitlines()) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


def test_a_run_of_less_than_one_chunk_says_at_start_how_it_is_rounded(tmp_path, capsys):
    tiny = [a for a in TINY if not a.startswith("train.total_steps")] + ["train.total_steps=150"]
    with pytest.raises(Built):
        run.main([*tiny, f"run.dir={tmp_path / 'run'}"], trainer_hook=stop_when_built)
    assert ("train.total_steps=150 is rounded up to 400 env steps = 1 chunk of 400 (train.num_envs x "
            "train.iterations_per_chunk)") in capsys.readouterr().out


def test_whole_chunks_are_not_rounded_and_more_chunks_are_said_as_such():
    import pddpg_jax as pj
    cfg = pj.Config(env="fast", train=dict(total_steps=1000, num_envs=10, iterations_per_chunk=10, learning_starts=0))
    assert runner.rounding_note(cfg) is None
    assert runner.rounding_note(cfg.replace(train={"total_steps": 1001})).startswith(
        "train.total_steps=1,001 is rounded up to 1,100 env steps = 11 chunks of 100")


def test_resume_with_a_conflicting_config_is_refused(full_run):
    d, _ = full_run
    proc = cli(f"resume={d}", "train.num_envs=16", "agent.gamma=0.9")
    assert proc.returncode == 2 and "cannot resume" in proc.stderr and "train.num_envs" in proc.stderr and "agent.gamma" in proc.stderr


def test_sigint_checkpoints_and_resume_matches_an_uninterrupted_run(full_run, tmp_path):
    d_full, _ = full_run
    d = tmp_path / "run"
    proc = start(*TINY, f"run.dir={d}")
    wait_for(lambda: len(read_jsonl(str(d / "metrics.jsonl"))) >= 3)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "SIGINT: stopped at env step" in out and f"resume={d}" in out
    stopped_at = read_jsonl(str(d / "metrics.jsonl"))[-1]["env_steps"]
    assert stopped_at < 12000 and final_state(d)[1] == stopped_at
    assert (d / "learning_curve.png").is_file()  # an interrupted run gets its curve too

    resumed = cli(f"resume={d}", "run.quiet=true")
    assert resumed.returncode == 0, resumed.stderr
    assert f"resuming {d} from env step {stopped_at:,}" in resumed.stdout
    a, step_a = final_state(d_full)
    b, step_b = final_state(d)
    assert step_a == step_b == 12000
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        np.testing.assert_allclose(x, y, rtol=1e-6, atol=1e-6)
    assert comparable(read_jsonl(str(d / "metrics.jsonl"))) == comparable(read_jsonl(str(d_full / "metrics.jsonl")))


def test_kill_9_then_resume_finishes_the_same_run(full_run, tmp_path):
    d_full, _ = full_run
    d = tmp_path / "run"
    proc = start(*TINY, f"run.dir={d}")
    ckpts = d / "checkpoints"
    wait_for(lambda: ckpts.is_dir() and any(p.name.isdigit() for p in ckpts.iterdir()))
    proc.send_signal(signal.SIGKILL)  # in the middle of training, possibly inside the next save
    proc.wait(timeout=60)
    assert proc.returncode == -signal.SIGKILL  # killed, not finished
    assert read_jsonl(str(d / "metrics.jsonl"))[-1]["env_steps"] < 12000 and not (ckpts / "12000").exists()
    resumed = cli(f"resume={d}", "run.quiet=true")
    assert resumed.returncode == 0, resumed.stderr
    a, _ = final_state(d_full)
    b, step = final_state(d)
    assert step == 12000
    for x, y in zip(jax.tree.leaves(a.agent), jax.tree.leaves(b.agent)):
        np.testing.assert_allclose(x, y, rtol=1e-6, atol=1e-6)


# Chunks of 12,000 env steps: a few seconds each on a CPU, time to press Ctrl-C twice within one.
LONG = [a for a in TINY if not a.startswith(("train.total_steps", "train.iterations_per_chunk", "run.checkpoint_every",
                                             "run.quiet"))] + ["train.total_steps=36000", "train.iterations_per_chunk=1500"]


def ctrl_c_twice(run_dir, *args, checkpoint=None):
    """Starts a run, presses Ctrl-C once the first chunk is logged (and `checkpoint` saved) and
    again once the run says it will stop; returns (seconds from the second Ctrl-C to the exit,
    exit code, stdout, stderr)."""
    out = run_dir.parent / "stdout.txt"
    with open(out, "w") as f:
        proc = start(*LONG, f"run.dir={run_dir}", *args, stdout=f)
        wait_for(lambda: read_jsonl(str(run_dir / "metrics.jsonl")))
        if checkpoint is not None:  # orbax renames it into place when complete
            wait_for(lambda: (run_dir / "checkpoints" / str(checkpoint)).is_dir())
        proc.send_signal(signal.SIGINT)
        wait_for(lambda: "SIGINT: stopping after this chunk" in out.read_text(), timeout=30)
        assert proc.poll() is None, "the message came only when the chunk had ended"
        t0 = time.perf_counter()
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=60)
    return time.perf_counter() - t0, proc.returncode, out.read_text(), proc.stderr.read()


def test_a_second_ctrl_c_stops_at_once_and_resume_continues_from_the_last_checkpoint(tmp_path):
    d = tmp_path / "run"
    seconds, code, out, err = ctrl_c_twice(d, "run.checkpoint_every=12000", checkpoint=12000)
    assert code == 130 and seconds < 5, (seconds, err)
    assert err == f"SIGINT again: stopped at once, without a checkpoint; resume={d} continues from env step 12,000\n"
    assert [r["env_steps"] for r in read_jsonl(str(d / "metrics.jsonl"))] == [12000]
    resumed = cli(f"resume={d}", "run.quiet=true")
    assert resumed.returncode == 0 and f"resuming {d} from env step 12,000" in resumed.stdout, resumed.stderr
    assert [r["env_steps"] for r in read_jsonl(str(d / "metrics.jsonl"))] == [12000, 24000, 36000]


def test_in_a_small_run_a_second_ctrl_c_soon_after_the_first_stops_at_once_and_removes_the_lock(tmp_path):
    """Chunks of a fraction of a second: the second Ctrl-C lands after the chunk, its checkpoint saved,
    while the run writes its plot; it stops at once there too."""
    d = tmp_path / "run"
    out = tmp_path / "stdout.txt"
    with open(out, "w") as f:
        proc = start(*TINY, f"run.dir={d}", stdout=f)
        wait_for(lambda: len(read_jsonl(str(d / "metrics.jsonl"))) >= 2)
        proc.send_signal(signal.SIGINT)
        wait_for(lambda: "checkpoint saved" in out.read_text(), timeout=60)
        time.sleep(0.3)  # into the plot (a second or more: matplotlib)
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=60)
    err = proc.stderr.read()
    assert proc.returncode == 130 and "Traceback" not in err and "KeyboardInterrupt" not in err, err
    assert err.startswith("SIGINT again: stopped at once, without a checkpoint; resume=") and len(err.splitlines()) == 1
    assert not (d / ".lock").exists()


def test_resume_of_a_run_without_a_checkpoint_says_so_and_starts_over_without_duplicate_rows(tmp_path):
    d = tmp_path / "run"
    _, code, _, err = ctrl_c_twice(d, "run.checkpoint_every=0")
    assert code == 130 and err == f"SIGINT again: stopped at once, without a checkpoint; no checkpoint yet: resume={d} starts the run over\n"
    resumed = cli(f"resume={d}", "run.quiet=true")
    assert resumed.returncode == 0 and f"{d} has no checkpoint yet: starting its run from the beginning" in resumed.stdout
    rows = read_jsonl(str(d / "metrics.jsonl"))
    assert [r["env_steps"] for r in rows] == [12000, 24000, 36000]
    assert (d / "metrics.csv").read_text().count("\n") == 4  # header and three rows


def test_non_finite_loss_stops_and_keeps_the_last_good_checkpoint(tmp_path, capsys):
    def inject_nan(trainer):
        def run_chunk(state):
            state, metrics = trainer.run_chunk(state)
            poisoned = state.env_steps > 4000
            metrics["critic_loss"] = jax.numpy.where(poisoned, jax.numpy.nan, metrics["critic_loss"])
            return state, metrics
        return trainer._replace(run_chunk=run_chunk)

    d = tmp_path / "run"
    code = run.main([*TINY, f"run.dir={d}"], trainer_hook=inject_nan)
    err = capsys.readouterr().err
    assert code == 3
    assert "non-finite loss or parameters at env step 4,400; stopped (last good checkpoint: env step 4,000)" in err
    state, step = final_state(d)
    assert step == 4000 and all(np.isfinite(np.asarray(x)).all() for x in jax.tree.leaves(state.agent))


def test_a_full_disk_is_one_clear_error(tmp_path, capsys, monkeypatch):
    from pddpg_jax import metrics_log

    def no_space(self, metrics, evaluated=False):
        raise OSError(28, "No space left on device")
    monkeypatch.setattr(metrics_log.MetricsLog, "write", no_space)
    code = run.main([*TINY, f"run.dir={tmp_path / 'run'}"])
    err = capsys.readouterr().err
    assert code == 1 and err.strip() == f"error: writing to {str(tmp_path / 'run')!r} failed: No space left on device"


# Damaged checkpoints: each damage a user met, planted in a copy of the tiny run's newest checkpoint
# (full_run keeps 10,000 and 12,000; only 12,000 holds the replay buffer).
def write_garbage(path):
    path.write_bytes(b"\xff\xfe garbage \x00\x9c")


def empty_all(files):
    for f in files:
        f.write_bytes(b"")


DAMAGE = {  # how, and what the one line says about it
    "state/_METADATA garbage": (lambda c: write_garbage(c / "state" / "_METADATA"), "UnicodeDecodeError: 'utf-8'"),
    "replay/ocdbt files emptied": (lambda c: empty_all((c / "replay").glob("ocdbt.process_0/d/*")),
                                   "OUT_OF_RANGE: replay"),
    "state/d files emptied": (lambda c: empty_all((c / "state" / "d").iterdir()), "OUT_OF_RANGE: state/d/"),
}


def damaged_copy(full_run, tmp_path, damage, steps=(12000,)):
    import shutil
    d = tmp_path / "run"
    shutil.copytree(full_run[0], d)
    for step in steps:
        DAMAGE[damage][0](d / "checkpoints" / str(step))
    return d


@pytest.mark.parametrize("damage", DAMAGE)
def test_a_damaged_newest_checkpoint_is_named_in_one_line_and_the_newest_intact_one_is_used(full_run, tmp_path,
                                                                                           capsys, damage):
    d = damaged_copy(full_run, tmp_path, damage)
    _, step = final_state(d)
    err = capsys.readouterr().err
    assert step == 10000 and len(err.splitlines()) == 1, err
    assert err.startswith(f"checkpoint 12,000 cannot be read ({DAMAGE[damage][1]}") and "Traceback" not in err
    assert err.endswith("); using checkpoint 10,000, the newest intact one\n"), err


def test_resume_after_a_damaged_checkpoint_continues_from_the_newest_intact_one(full_run, tmp_path, capsys):
    d = damaged_copy(full_run, tmp_path, "state/d files emptied")
    assert run.main([f"resume={d}", "run.quiet=true"]) == 0
    out, err = capsys.readouterr()
    assert err.startswith("checkpoint 12,000 cannot be read (OUT_OF_RANGE: state/d/") and len(err.splitlines()) == 1
    assert err.endswith("using checkpoint 10,000, the newest intact one; kept as checkpoints/12000.damaged\n"), err
    assert f"resuming {d} from env step 10,000 (checkpoint without replay buffer: refilling it)" in out
    assert (d / "checkpoints" / "12000.damaged").is_dir() and final_state(d)[1] == 12000
    assert [r["env_steps"] for r in read_jsonl(str(d / "metrics.jsonl"))] == list(range(400, 12001, 400))


def test_when_no_checkpoint_can_be_read_every_command_says_how_to_start_over(full_run, tmp_path, capsys):
    from pddpg_jax.commands import render
    d = damaged_copy(full_run, tmp_path, "state/d files emptied", steps=(10000, 12000))
    before = sorted(p.name for p in (d / "checkpoints").iterdir())
    line = (f"error: no checkpoint of {str(d)!r} can be read: checkpoint 12,000 cannot be read (OUT_OF_RANGE: "
            f"state/d/")
    advice = (f"nor can the 1 older one; to start the run over, move {d / 'checkpoints'} aside and run: "
              f"python -m pddpg_jax.run resume={d}\n")
    proc = cli(str(d), module="pddpg_jax.evaluate")  # a process of its own: orbax's threads print at its end too
    assert proc.returncode == 2 and proc.stderr.startswith(line) and proc.stderr.endswith(advice), proc.stderr
    assert len(proc.stderr.splitlines()) == 1, proc.stderr
    with pytest.raises(SystemExit) as stop:
        render.main([str(d)])
    err = capsys.readouterr().err
    assert stop.value.code == 2 and err.startswith(line) and err.endswith(advice) and len(err.splitlines()) == 1
    assert run.main([f"resume={d}", "run.quiet=true"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(line) and err.endswith(advice) and len(err.splitlines()) == 1, err
    assert sorted(p.name for p in (d / "checkpoints").iterdir()) == before  # nothing moved or lost


def test_a_checkpoint_of_another_training_state_layout_is_named_by_its_version(full_run, tmp_path, capsys):
    import json
    import shutil
    d = tmp_path / "run"
    shutil.copytree(full_run[0], d)
    for fmt in (d / "checkpoints").glob("*/format/*"):
        if fmt.is_file() and fmt.read_text().startswith("{"):
            fmt.write_text(json.dumps({"version": 1, "layout": "0123abcd"}))
    with pytest.raises(rundir.RunDirError, match=r"checkpoint 12,000 cannot be read \(it was written as checkpoint "
                       r"format 1, training-state layout 0123abcd; this pddpg_jax reads format 1, layout [0-9a-f]{8}: "
                       r"read it with the version of pddpg_jax that wrote it\), nor can the 1 older one"):
        final_state(d)
    # A checkpoint from before formats were stored (version 0) is still read when it fits.
    for fmt in (d / "checkpoints").glob("*/format"):
        shutil.rmtree(fmt)
    assert final_state(d)[1] == 12000


def test_a_checkpoint_write_that_fails_stops_in_one_line_and_resume_continues_from_the_previous_one(tmp_path, capsys,
                                                                                                   monkeypatch):
    import resource
    from pddpg_jax import checkpoint

    save, saved = checkpoint.save, []

    def second_save_fails(mgr, step, state, buffer="all"):
        """The second checkpoint's files may hold at most 1,000 bytes: its writes fail for real (EFBIG)."""
        saved.append(step)
        if len(saved) != 2:
            return save(mgr, step, state, buffer)
        limit = resource.getrlimit(resource.RLIMIT_FSIZE)
        previous = signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a failed write, not a killed process
        resource.setrlimit(resource.RLIMIT_FSIZE, (1000, limit[1]))
        try:
            return save(mgr, step, state, buffer)
        finally:
            resource.setrlimit(resource.RLIMIT_FSIZE, limit)
            signal.signal(signal.SIGXFSZ, previous)

    monkeypatch.setattr(checkpoint, "save", second_save_fails)
    d = tmp_path / "run"
    assert run.main([*TINY, f"run.dir={d}"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("error: checkpoint 4,000 could not be written (") and "File too large" in err, err
    assert err.endswith(f"); checkpoint 2,000 and the logs are intact: resume={d} continues from it\n"), err
    assert len(err.splitlines()) == 1 and sorted(p.name for p in (d / "checkpoints").iterdir()) == ["2000"]
    assert [r["env_steps"] for r in read_jsonl(str(d / "metrics.jsonl"))] == list(range(400, 4001, 400))
    monkeypatch.setattr(checkpoint, "save", save)
    assert run.main([f"resume={d}", "run.quiet=true"]) == 0
    assert f"resuming {d} from env step 2,000" in capsys.readouterr().out
    assert [r["env_steps"] for r in read_jsonl(str(d / "metrics.jsonl"))] == list(range(400, 12001, 400))
    assert final_state(d)[1] == 12000

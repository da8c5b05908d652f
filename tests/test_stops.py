"""A stop (Ctrl-C, SIGTERM) at any moment of a real run's start-up: one line, exit 130 (143), no crash, and
nothing half-made left behind (issue 40: a Ctrl-C while compiling ended in a segmentation fault, and left a
config.yaml that made the same run.dir refused)."""
import os
import signal
import subprocess
import sys
import time

import pytest

from pddpg_jax import rundir
from pddpg_jax.metrics_log import read_jsonl
from test_cli import LONG, TINY, cli, wait_for

# No persistent compilation cache: the first chunk's program compiles for seconds, a window to stop in.
UNCACHED = {"JAX_ENABLE_COMPILATION_CACHE": "false"}
SHOWN = [a for a in TINY if a != "run.quiet=true"]  # prints "run directory: ..." once its state is built


def start(run_dir, out, *args, env=None, base=SHOWN):
    return subprocess.Popen([sys.executable, "-m", "pddpg_jax.run", *base, f"run.dir={run_dir}", *args], stdout=out,
                            stderr=subprocess.PIPE, text=True, env={**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})})


def stop(proc, sig):
    proc.send_signal(sig)
    t0 = time.perf_counter()
    _, err = proc.communicate(timeout=60)
    return time.perf_counter() - t0, err


WHEN = {  # the moment of start-up, and how the test knows it has come
    "importing": lambda d, out: time.sleep(0.3),
    "building": lambda d, out: wait_for(lambda: (d / "config.yaml").exists()),  # then init compiles
    "compiling the first chunk": lambda d, out: wait_for(lambda: "run directory:" in out.read_text()),
}


@pytest.mark.parametrize("when, sig", [("importing", signal.SIGINT), ("building", signal.SIGTERM),
                                       ("compiling the first chunk", signal.SIGINT)])
def test_a_stop_while_starting_ends_at_once_in_one_line_and_leaves_no_run_directory(tmp_path, when, sig):
    d, out_file = tmp_path / "run", tmp_path / "stdout.txt"
    with open(out_file, "w") as out:
        proc = start(d, out, env=UNCACHED)
        WHEN[when](d, out_file)
        seconds, err = stop(proc, sig)
    name, code = signal.Signals(sig).name, 128 + sig
    assert proc.returncode == code and seconds < 5, (when, proc.returncode, seconds, err)
    assert err == f"{name}: stopped while starting, before the first chunk; nothing was written\n", err
    assert "step " not in out_file.read_text()  # no chunk had ended: the stop came while starting
    assert not d.exists(), sorted(p.name for p in d.iterdir())
    rundir.check_usable(str(d), new=True)  # the same run.dir is accepted again


def test_after_a_stop_while_compiling_the_same_run_dir_trains(tmp_path):
    d, out_file = tmp_path / "run", tmp_path / "stdout.txt"
    d.mkdir()  # a directory the user made (empty): it stays, emptied again
    with open(out_file, "w") as out:
        proc = start(d, out, env=UNCACHED)
        WHEN["compiling the first chunk"](d, out_file)
        _, err = stop(proc, signal.SIGINT)
    assert proc.returncode == 130 and err.endswith("nothing was written\n") and list(d.iterdir()) == [], err
    again = cli(*TINY, f"run.dir={d}")
    assert again.returncode == 0 and "done: 12,000 env steps" in again.stdout, again.stderr


def test_a_stop_after_the_first_chunk_saves_one_while_resuming_changes_nothing_and_evaluate_stops_too(tmp_path):
    d, out_file = tmp_path / "run", tmp_path / "stdout.txt"
    with open(out_file, "w") as out:
        proc = start(d, out, base=LONG)  # chunks of seconds: the stop comes inside the second one
        wait_for(lambda: read_jsonl(str(d / "metrics.jsonl")))
        _, err = stop(proc, signal.SIGTERM)  # after the first chunk: stops after the current one, with a checkpoint
    assert proc.returncode == 143 and err == "", err
    assert "SIGTERM: stopped at env step" in out_file.read_text() and "checkpoint saved" in out_file.read_text()
    sessions, steps = (d / "sessions.jsonl").read_text(), sorted(p.name for p in (d / "checkpoints").iterdir())
    with open(out_file, "w") as out:
        proc = subprocess.Popen([sys.executable, "-m", "pddpg_jax.run", f"resume={d}"], stdout=out,
                                stderr=subprocess.PIPE, text=True, env={**os.environ, "PYTHONUNBUFFERED": "1", **UNCACHED})
        wait_for(lambda: f"resuming {d}" in out_file.read_text())
        _, err = stop(proc, signal.SIGINT)
    assert proc.returncode == 130 and err == f"SIGINT: stopped while starting, before the first chunk; resume={d} " \
                                             "continues the run\n", err
    assert (d / "sessions.jsonl").read_text() == sessions, "a resume that trained nothing recorded a session"
    assert sorted(p.name for p in (d / "checkpoints").iterdir()) == steps and not (d / ".lock").exists()
    resumed = cli(f"resume={d}", "run.quiet=true")
    assert resumed.returncode == 0 and "done: 36,000 env steps" in resumed.stdout, resumed.stderr
    assert len((d / "sessions.jsonl").read_text().splitlines()) == 2
    # evaluate and render stop at once too, whenever the stop comes (here: restoring or compiling, ~5 s in).
    proc = subprocess.Popen([sys.executable, "-m", "pddpg_jax.evaluate", str(d)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env={**os.environ, **UNCACHED})
    time.sleep(5)
    assert proc.poll() is None, "evaluate ended before the stop came"
    _, err = stop(proc, signal.SIGINT)
    assert proc.returncode == 130 and err == "SIGINT: stopped; nothing was written\n", err

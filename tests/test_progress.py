"""The ETA comes from the average rate since the first (compiling) chunk, pauses included."""
import math

import pytest

from pddpg_jax import progress


def test_eta_uses_the_average_rate_after_the_first_chunk(monkeypatch, capsys):
    clock = iter([90.0, 100.0, 110.0, 130.0, 130.0])  # the start, after the compiling chunk, then two more chunks
    monkeypatch.setattr(progress.time, "perf_counter", lambda: next(clock))
    p = progress.Progress(total_steps=1000, quiet=True)
    # Warm-up chunks (random actions, far faster than training) give no ETA and do not count.
    assert math.isnan(p.remaining_seconds(50, chunk_rate=5000.0, trained=False))
    # The first chunk's own rate is all there is: (1000 - 100) / 50.
    assert p.remaining_seconds(100, chunk_rate=50.0) == pytest.approx(18.0)
    # 100 steps in 10 s since then: 10/s, although the last chunk alone claims 1000/s
    # (an evaluation or a checkpoint took the rest of the time).
    assert p.remaining_seconds(200, chunk_rate=1000.0) == pytest.approx(80.0)
    p.update(300, {"env_steps_per_s": 1000.0, "eval_return": 5.0})
    assert "ETA 1m45s" in capsys.readouterr().out  # 200 steps in 30 s: 700 left take 105 s


@pytest.mark.parametrize("seconds, eta", [(19 * 3600 + 56 * 60 + 53, "19h57m"), (3599.6, "1h00m"), (245, "4m05s"),
                                          (9.4, "9s"), (float("nan"), "?")])
def test_the_eta_reads_as_a_duration(seconds, eta):
    assert progress.hms(seconds) == eta


def test_off_a_terminal_every_chunk_is_one_plain_line(capsys):
    p = progress.Progress(total_steps=1000, terminal=False)
    with p:
        for steps in (250, 500, 750, 1000):
            p.update(steps, {"env_steps_per_s": 100.0, "train_return": 1.5}, trained=steps > 250)
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 4 and lines[0].startswith("step 250/1,000") and "warm-up" in lines[0]
    assert all("\x1b" not in line and len(line) < 120 for line in lines)  # no escape codes, not cut


def test_before_a_rate_is_known_the_eta_is_the_cpu_floor_and_the_first_chunk_says_its_time(monkeypatch, capsys):
    clock = iter([0.0, 250.0, 250.0, 300.0])
    monkeypatch.setattr(progress.time, "perf_counter", lambda: next(clock))
    p = progress.Progress(total_steps=1000, quiet=True, floor_seconds=40_000.0)
    assert p.floor_eta(0) == ">11h07m"  # not "?": the run says what it costs before its first chunk ends
    p.update(250, {"env_steps_per_s": 100.0}, trained=False)  # a warm-up chunk: still no rate to go by
    p.update(500, {"env_steps_per_s": 100.0}, trained=True)  # quiet, no evaluation: no line
    lines = capsys.readouterr().out.splitlines()
    assert lines == ["step 250/1,000  100 steps/s  ETA >8h20m  (warm-up: random actions)  first chunk 4m10s, "
                     "compiling included"], lines

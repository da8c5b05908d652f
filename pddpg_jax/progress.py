"""Progress of a run: a live bar on a terminal (rich), one plain line per chunk elsewhere (logs,
nohup, CI), or one line per evaluation with run.quiet.

The ETA comes from the average rate since the first chunk that trained throughout: the chunks
before it compile or only collect random warm-up steps, which run far faster than training.
"""
from __future__ import annotations

import sys
import time

from rich.progress import BarColumn, MofNCompleteColumn, Progress as RichProgress, TextColumn


class Progress:
    def __init__(self, total_steps: int, start_steps: int = 0, quiet: bool = False, terminal: bool | None = None,
                 floor_seconds: float | None = None, started: float | None = None):
        self.total = total_steps
        self.quiet = quiet
        self.since = None  # (time, steps) at the end of the first chunk that trained throughout
        # A floor on the whole run's time (cpu_cost): the ETA until a rate is measured ("ETA >11h", not "?").
        self.floor = floor_seconds
        # the first chunk's time includes its compiling (`started`: when a caller that compiles ahead began)
        self.started = time.perf_counter() if started is None else started
        self.first = True
        self.bar = None
        if not quiet and (sys.stdout.isatty() if terminal is None else terminal):
            self.bar = RichProgress(
                TextColumn("[bold]env steps"), BarColumn(), MofNCompleteColumn(),
                TextColumn("{task.fields[rate]}"), TextColumn("ETA {task.fields[eta]}"),
                TextColumn("{task.fields[info]}"), transient=False)
            self.task = self.bar.add_task("train", total=total_steps, completed=start_steps,
                                          rate="compiling the first chunk...", eta=self.floor_eta(start_steps),
                                          info="")

    def __enter__(self):
        if self.bar is not None:
            self.bar.start()
        return self

    def __exit__(self, *exc):
        self.stop()

    def stop(self):
        if self.bar is not None:
            self.bar.stop()

    def floor_eta(self, steps: int) -> str:
        """The ETA before a rate is known: more than the floor's share of the steps left, or "?"."""
        if self.floor is None:
            return "?"
        return f">{hms(self.floor * (self.total - steps) / self.total)}"

    def remaining_seconds(self, steps: int, chunk_rate: float, trained: bool = True) -> float:
        """Seconds left at the average rate since the first chunk that trained throughout (with
        evaluations and checkpoints); that chunk's own rate until a second one ends; NaN before."""
        if not trained:
            return float("nan")
        now = time.perf_counter()
        if self.since is None:
            self.since = (now, steps)
        t1, s1 = self.since
        rate = (steps - s1) / (now - t1) if steps > s1 and now > t1 else chunk_rate
        return (self.total - steps) / rate if rate > 0 else float("nan")

    def update(self, steps: int, row: dict, trained: bool = True):
        """After a chunk: `row` is its logged metrics; `trained`: every iteration of it made updates."""
        rate = row.get("env_steps_per_s") or 0.0
        remaining = self.remaining_seconds(steps, rate, trained)
        info = f"eval {row['eval_return']:.1f}" if row.get("eval_return") is not None else ""
        if row.get("train_return") is not None:
            info += f"  train {row['train_return']:.1f}"
        if not trained:
            info += "  (warm-up: random actions)"
        first, self.first = self.first, False
        if first:  # said once, as soon as known (a CPU run's first chunk may take minutes)
            info += f"  first chunk {hms(time.perf_counter() - self.started)}, compiling included"
        eta = hms(remaining) if remaining == remaining else self.floor_eta(steps)
        if self.bar is not None:
            self.bar.update(self.task, completed=steps, rate=f"{rate:,.0f} steps/s", eta=eta, info=info.strip())
            return
        if first or not self.quiet or row.get("eval_return") is not None or steps >= self.total:
            print(f"step {steps:,}/{self.total:,}  {rate:,.0f} steps/s  ETA {eta}  {info.strip()}",
                  file=sys.stdout, flush=True)


def hms(seconds: float) -> str:
    """A duration as "19h57m", "4m05s" or "9s" (a clock time like 19:56:53 reads as a time of day)."""
    if seconds != seconds:
        return "?"
    seconds = round(seconds)
    if seconds >= 3600:
        minutes = round(seconds / 60)
        return f"{minutes // 60}h{minutes % 60:02d}m"
    if seconds >= 60:
        return f"{seconds // 60}m{seconds % 60:02d}s"
    return f"{seconds}s"

"""Metric sinks for a run directory: JSON Lines (the source of truth), CSV and TensorBoard.

A value a chunk does not have is null (CSV: empty): no episode has ended yet, no evaluation in this
chunk. An evaluation whose return is NaN (a policy that diverged) is logged as NaN, Python's JSON
for it (CSV: nan), so that it is not read as "not evaluated" and plots show it as a gap."""
from __future__ import annotations

import csv
import json
import math
import os

COLUMNS = ("env_steps", "epoch", "wall_time", "env_steps_per_s", "train_return", "overall_reward", "reward_history",
           "eval_return", "eval_return_std", "critic_loss", "actor_loss", "td_abs", "q", "beta", "is_weight",
           "param_noise_sigma", "param_noise_distance", "param_noise_acting_distance", "updates", "episodes", "replay_lost_final_obs")


EVALUATION = ("eval_return", "eval_return_std")


def _clean(value):
    value = float(value)
    return None if math.isnan(value) else value


def row_of(metrics: dict, evaluated: bool = False) -> dict:
    """The logged row of a chunk's metrics; `evaluated`: the chunk's eval_return comes from an evaluation
    (a NaN there is kept, not taken for "not evaluated")."""
    row = {k: _clean(metrics[k]) if k in metrics else None for k in COLUMNS}
    if evaluated:
        row.update({k: float(metrics[k]) for k in EVALUATION if k in metrics})
    row["env_steps"] = int(metrics["env_steps"])
    return row


class MetricsLog:
    """Appends one row per chunk to metrics.jsonl and metrics.csv, and scalars to TensorBoard."""

    def __init__(self, run_dir: str, tensorboard: bool = True, resume_from_step: int | None = None):
        self.jsonl = os.path.join(run_dir, "metrics.jsonl")
        self.csv = os.path.join(run_dir, "metrics.csv")
        if resume_from_step is not None:
            # Rows written after the checkpoint we resume from are recomputed: drop them.
            rows = [r for r in read_jsonl(self.jsonl) if r["env_steps"] <= resume_from_step]
            with open(self.jsonl, "w") as f:
                f.writelines(json.dumps(r) + "\n" for r in rows)
            self._rewrite_csv(rows)
        elif not os.path.exists(self.csv):
            self._rewrite_csv([])
        self.writer = None
        if tensorboard:
            from tensorboardX import SummaryWriter
            self.writer = SummaryWriter(os.path.join(run_dir, "tensorboard"), purge_step=resume_from_step)

    def _rewrite_csv(self, rows):
        with open(self.csv, "w", newline="") as f:
            w = csv.DictWriter(f, COLUMNS, extrasaction="ignore")
            w.writeheader()
            w.writerows(rows)

    def write(self, metrics: dict, evaluated: bool = False) -> dict:
        """Appends the row of a chunk's metrics (see row_of) and returns it."""
        row = row_of(metrics, evaluated)
        with open(self.jsonl, "a") as f:
            f.write(json.dumps(row) + "\n")
        with open(self.csv, "a", newline="") as f:
            csv.DictWriter(f, COLUMNS, extrasaction="ignore").writerow(row)
        if self.writer is not None:
            for k, v in row.items():
                if v is not None and k != "env_steps" and math.isfinite(v):
                    self.writer.add_scalar(k, v, row["env_steps"])
            self.writer.flush()
        return row

    def close(self):
        if self.writer is not None:
            self.writer.close()


def read_jsonl(path: str) -> list[dict]:
    if not os.path.exists(path):
        return []
    with open(path) as f:
        return [json.loads(line) for line in f if line.strip()]


def read_csv(path: str) -> list[dict]:
    """metrics.csv's rows as read_jsonl gives metrics.jsonl's: an empty cell is None, "nan" NaN."""
    if not os.path.exists(path):
        return []
    with open(path, newline="") as f:
        rows = [{k: float(r[k]) if r.get(k) not in (None, "") else None for k in COLUMNS} for r in csv.DictReader(f)]
    return [{**r, "env_steps": int(r["env_steps"])} for r in rows]


def read_rows(run_dir: str) -> list[dict]:
    """A run's rows: metrics.jsonl, or metrics.csv where only that is kept (a committed results tree
    keeps one copy of each run's rows: experiments/results/paper)."""
    jsonl = os.path.join(run_dir, "metrics.jsonl")
    return read_jsonl(jsonl) if os.path.exists(jsonl) else read_csv(os.path.join(run_dir, "metrics.csv"))

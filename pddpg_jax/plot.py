"""The learning-curve PNG of a run: eval and train returns, and the paper's two curves."""
from __future__ import annotations

import os

from pddpg_jax.metrics_log import read_jsonl


def learning_curve(run_dir: str, title: str = "") -> str:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = read_jsonl(os.path.join(run_dir, "metrics.jsonl"))
    fig, (ax_steps, ax_time) = plt.subplots(1, 2, figsize=(11, 4))
    for key, label in (("eval_return", "eval return (deterministic actor)"), ("train_return", "train episode return"),
                       ("overall_reward", "overall reward (mean of all training episodes)"),
                       ("reward_history", "reward history (mean of the last 100)")):
        pts = [(r["env_steps"], r.get("wall_time"), r[key]) for r in rows if r.get(key) is not None]
        if pts:
            ax_steps.plot([p[0] for p in pts], [p[2] for p in pts], label=label, marker="o" if key == "eval_return" else None)
            if key == "eval_return" and all(p[1] is not None for p in pts):
                ax_time.plot([p[1] / 60 for p in pts], [p[2] for p in pts], marker="o")
    ax_steps.set(xlabel="env steps", ylabel="return", title=title)
    ax_time.set(xlabel="wall-clock minutes", ylabel="eval return", title="eval return over time")
    ax_steps.legend(fontsize=7)
    fig.tight_layout()
    path = os.path.join(run_dir, "learning_curve.png")
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path

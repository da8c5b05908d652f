"""Does a change leave training's results alone? Runs one short training program with whatever
pddpg_jax is on the path and saves its metrics per chunk; --compare prints how far two such files
differ. For two commits, one process each, the same card:

    PYTHONPATH=old_tree python experiments/same_results.py --out old.json
    PYTHONPATH=new_tree python experiments/same_results.py --out new.json
    python experiments/same_results.py --compare old.json new.json

The program is `make_train(cfg)(PRNGKey(seed))` for a small ant run (adaptive noise, PER) unless
--env / --noise say otherwise; only options that every commit's Config knows are set.
"""
from __future__ import annotations

from pddpg_jax import guard  # first: a bad environment (MUJOCO_GL) is one line, not a traceback

import argparse
import json
import os
import sys

import numpy as np

METRICS = ("critic_loss", "actor_loss", "td_abs", "q", "beta", "train_return", "eval_return", "param_noise_sigma",
           "param_noise_distance", "env_steps", "updates")


def run(args) -> dict:
    import jax
    import pddpg_jax as pj

    cfg = pj.Config(env=args.env, noise=args.noise,
                    train=dict(total_steps=args.num_envs * args.iterations * args.chunks, num_envs=args.num_envs,
                               iterations_per_chunk=args.iterations, updates_per_iteration=4, batch_size=1024,
                               learning_starts=args.num_envs * args.iterations, eval_every_chunks=args.chunks,
                               num_eval_envs=8),
                    replay=dict(capacity=2**18))
    _, metrics = jax.jit(pj.make_train(cfg))(jax.random.PRNGKey(args.seed))
    out = {k: np.asarray(metrics[k], np.float64).tolist() for k in METRICS if k in metrics}
    out["device"] = jax.devices()[0].device_kind
    return out


def compare(a: dict, b: dict) -> int:
    print("| metric | max relative difference | chunks |\n|---|---|---|")
    worst = 0.0
    for k in METRICS:
        if k not in a or k not in b:
            print(f"| {k} | only in {'the first' if k in a else 'the second' if k in b else 'neither'} | |")
            continue
        x, y = np.asarray(a[k]), np.asarray(b[k])
        both = np.isfinite(x) & np.isfinite(y)
        if not np.array_equal(np.isfinite(x), np.isfinite(y)):
            print(f"| {k} | NaN in one only | {len(x)} |")
            worst = np.inf
            continue
        rel = np.max(np.abs(x[both] - y[both]) / np.maximum(np.abs(x[both]), 1e-6), initial=0.0)
        worst = max(worst, rel)
        print(f"| {k} | {rel:.3g} | {len(x)} |")
    print(f"\nworst: {worst:.3g} ({a['device']} vs {b['device']})")
    return 0


def main(argv=None) -> int:
    p = guard.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out")
    p.add_argument("--compare", nargs=2, metavar=("A", "B"))
    p.add_argument("--env", default="ant")
    p.add_argument("--noise", default="adaptive")
    p.add_argument("--num-envs", type=int, default=512)
    p.add_argument("--iterations", type=int, default=50, help="iterations per chunk")
    p.add_argument("--chunks", type=int, default=8)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    if not (args.compare or args.out):  # else the run's minutes would end in open(None)
        p.error("give --out FILE (to record a run) or --compare A B (two such files)")
    if args.compare:
        for path in args.compare:
            if not os.path.isfile(path):
                p.error(f"--compare {path!r} does not exist")
        try:
            a, b = (json.load(open(path)) for path in args.compare)
        except (json.JSONDecodeError, UnicodeDecodeError) as e:
            p.error(f"--compare: a file is not the JSON that --out writes ({e})")
        return compare(a, b)
    if not os.path.isdir(os.path.dirname(os.path.abspath(args.out))):
        p.error(f"--out {args.out!r}: its directory does not exist")
    with open(args.out, "w") as f:
        json.dump(run(args), f)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Measures the margins of tests/test_learning.py: its statistic over several seed sets, with the
library as it is and with planted bugs. Not collected by pytest (takes minutes per seed set).

    PYTHONPATH=. python tests/learning_margins.py --bases 0,1,2          # the test's config as it is
    PYTHONPATH=. python tests/learning_margins.py --bases 0,1 --bug td_sign
    PYTHONPATH=. python tests/learning_margins.py --bases 0 --set agent.tau=0.005   # a config variant

Each base key runs the test's own program (SEEDS seeds vmapped, compiled once), so base 0 is
exactly what the test runs. A planted bug monkeypatches the library inside this process only.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time

os.environ.setdefault("JAX_PLATFORMS", "cpu")
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import jax  # noqa: E402
import numpy as np  # noqa: E402

import pddpg_jax as pj  # noqa: E402
from pddpg_jax import agent as agent_lib  # noqa: E402
from test_learning import RETURN_THRESHOLD, SEEDS, VALUE_THRESHOLD, learning_config, seed_scores  # noqa: E402


def _td_sign(nets, target_actor, target_critic, reward, next_obs, terminated, gamma):
    next_q = agent_lib.q_values(nets, target_critic, next_obs, nets.actor.apply(target_actor, next_obs)).min(axis=-1)
    return reward - gamma * (1.0 - terminated) * next_q


def plant(bug: str):
    """Monkeypatches the library with one broken piece; returns config changes, if any."""
    if bug == "td_sign":            # TD target r - gamma Q' instead of r + gamma Q'
        agent_lib.td_target = _td_sign
    elif bug == "gamma_ignored":    # TD target r (gamma taken as 0)
        td = agent_lib.td_target
        agent_lib.td_target = lambda nets, ta, tc, r, no, term, gamma: td(nets, ta, tc, r, no, term, 0.0 * gamma)
    elif bug == "actor_descent":    # the actor minimises Q
        loss = agent_lib.actor_loss
        agent_lib.actor_loss = lambda *args: -loss(*args)
    elif bug == "targets_frozen":   # target networks never updated (tau effectively 0)
        agent_lib.soft_update = lambda target, online, tau: target
    elif bug == "critic_frozen":    # the critic (and its target) never updated
        update = agent_lib.update

        def frozen(agent, batch, weights, cfg, hp, nets):
            new, td, metrics = update(agent, batch, weights, cfg, hp, nets)
            return new.replace(critic=agent.critic, critic_opt=agent.critic_opt,
                               target_critic=agent.target_critic), td, metrics
        agent_lib.update = frozen
    elif bug == "random_forever":   # the longest warm-up a config allows: random actions, updates only at the end
        return {"train": {"learning_starts": learning_config().train.total_steps - 1}}
    elif bug:
        raise SystemExit(f"unknown bug {bug!r}")
    return {}


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--bases", default="0,1,2", help="base keys, one seed set of SEEDS seeds each")
    p.add_argument("--bug", default="", help="td_sign gamma_ignored actor_descent targets_frozen critic_frozen random_forever")
    p.add_argument("--set", action="append", default=[], help="section.field=JSON value, e.g. agent.tau=0.005")
    p.add_argument("--json", default="", help="append the results to this file")
    args = p.parse_args()

    changes = plant(args.bug)
    for item in args.set:
        key, value = item.split("=", 1)
        section, field = key.split(".")
        changes.setdefault(section, {})[field] = json.loads(value)
    cfg = learning_config()
    if "train" in changes:
        cfg = learning_config(**changes.pop("train"))
    if changes:
        cfg = cfg.replace(**changes)

    train = jax.jit(jax.vmap(pj.make_train(cfg)))
    key0 = jax.random.split(jax.random.PRNGKey(0), SEEDS)
    t0 = time.time()
    compiled = train.lower(key0).compile()
    print(f"bug={args.bug or 'none'} set={args.set} compile {time.time() - t0:.0f} s", flush=True)
    np.set_printoptions(linewidth=200)
    for base in [int(b) for b in args.bases.split(",")]:
        t0 = time.time()
        _, m = compiled(jax.random.split(jax.random.PRNGKey(base), SEEDS))
        evals = np.asarray(m["eval_return"])
        scores = seed_scores(evals)
        median = float(np.median(scores))
        q = np.asarray(m["q"])[:, -1]   # mean TD target of the last chunk's updates, per seed
        passes = median >= RETURN_THRESHOLD and float(np.median(q)) >= VALUE_THRESHOLD
        print(f"base {base} ({time.time() - t0:.0f} s): {'pass' if passes else 'FAIL'}; seed scores {scores.round(1)} "
              f"median {median:.1f} (threshold {RETURN_THRESHOLD}); last chunk's mean TD target {q.round(2)} "
              f"median {np.median(q):.2f} (threshold {VALUE_THRESHOLD}); peaks {evals.max(1).round(0)}\n"
              f"{evals.round(0).astype(int)}", flush=True)
        if args.json:
            with open(args.json, "a") as f:
                f.write(json.dumps({"bug": args.bug, "set": args.set, "base": base, "evals": evals.tolist(),
                                    "scores": scores.tolist(), "median": median,
                                    "q": np.asarray(m["q"]).tolist(), "td_abs": np.asarray(m["td_abs"]).tolist()}) + "\n")


if __name__ == "__main__":
    main()

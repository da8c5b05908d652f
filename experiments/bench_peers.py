"""Brax's own PPO and SAC beside PDDPG on the same card, in one process: eval return against
wall-clock and env steps.

The peers run `brax.training.agents.ppo` / `.sac` on Brax's MJX envs with the settings Brax
publishes for each env: the `train_fn` table of Brax's training colab (google/brax,
notebooks/training.ipynb), copied into PEER_SETTINGS below: PPO for ant, humanoid and halfcheetah,
SAC for hopper and walker2d. On a DM Control task (`dmc/<task>`) the peers are both, SAC and PPO, each
with the config MuJoCo Playground publishes for the task (`mujoco_playground.config.
dm_control_suite_params.brax_sac_config` / `brax_ppo_config`, read from the installed package), on
Playground's own env (MJX's JAX implementation) in Playground's training wrapper, as its own training
does. PDDPG runs our defaults for the env (`python -m pddpg_jax.run env=<env>`, the same config groups)
through the chunked library loop, evaluated after every chunk.

Brax's trainers call `jax.device_put_replicated`, which JAX has removed; `one_device_shim` puts it
back for one device (stack on a new leading axis of length len(devices), as the old function did),
and is installed only by this script.

Wall-clock includes compilation, as a user waits for it. Budgets: each env's peer gets its
published env steps times `--scale` (e.g. 0.1 for a quick look) and PDDPG the same number;
`--timesteps` gives every agent that many instead. `--pddpg-seconds peer` also stops PDDPG at the
wall-clock its env's peer took (run the peer first), which is all the goals need: reach PPO's final
return within half its time, beat SAC's at equal time. peers.md says, per env, whether they are met.
Brax's PPO runs whole training steps (983,040 env steps on Playground's DMC config), at least one per
epoch: under a small `--timesteps`, `ppo_within` gives it fewer epochs, so it stops at the training step
nearest the budget rather than after ninety. `--seeds` runs each agent once per seed, one after another
(seed by seed, so a run cut short has every agent's first seeds); with JAX_COMPILATION_CACHE_DIR set,
a later seed loads its programs from the cache.

    python experiments/bench_peers.py --envs ant hopper --out experiments/results/peers
    python experiments/bench_peers.py --envs dmc/walker_walk --agents peer --timesteps 627200 --seeds 0 1 2 \
        --out /tmp/dmc_peers   # Playground's SAC and PPO, 3 seeds (experiments/dmc_report.py --peers reads it)
    python experiments/bench_peers.py --envs inverted_pendulum --timesteps 4096 --small \
        --pddpg train.num_envs=16 train.batch_size=64 replay.capacity=8192 --out /tmp/peers   # CPU smoke, ~2 min

Writes <out>/curves.jsonl (one row per evaluation, with the run's env-step budget: a run whose last
row is short of it was stopped), <out>/<env>.png and <out>/peers.md.
"""
from __future__ import annotations

from pddpg_jax import guard  # first: a bad environment (MUJOCO_GL) is one line, not a traceback

import argparse
import json
import os
import time

import jax
import jax.numpy as jnp
import numpy as np

import report
from pddpg_jax.env_registry import ENVS, missing_extra, names

# Brax's training colab's train_fn table (google/brax notebooks/training.ipynb), per env.
_PPO_COMMON = dict(episode_length=1000, normalize_observations=True, action_repeat=1, num_minibatches=32,
                   learning_rate=3e-4)
_SAC_COMMON = dict(episode_length=1000, normalize_observations=True, action_repeat=1, discounting=0.997,
                   learning_rate=6e-4, num_envs=128, max_devices_per_host=1, max_replay_size=1048576,
                   min_replay_size=8192)
PEER_SETTINGS: dict[str, tuple[str, dict]] = {
    "ant": ("ppo", dict(_PPO_COMMON, num_timesteps=50_000_000, num_evals=10, reward_scaling=10, unroll_length=5,
                        num_updates_per_batch=4, discounting=0.97, entropy_cost=1e-2, num_envs=4096,
                        batch_size=2048, seed=1)),
    "humanoid": ("ppo", dict(_PPO_COMMON, num_timesteps=50_000_000, num_evals=10, reward_scaling=0.1,
                             unroll_length=10, num_updates_per_batch=8, discounting=0.97, entropy_cost=1e-3,
                             num_envs=2048, batch_size=1024, seed=1)),
    "halfcheetah": ("ppo", dict(_PPO_COMMON, num_timesteps=50_000_000, num_evals=20, reward_scaling=1,
                                unroll_length=20, num_updates_per_batch=8, discounting=0.95, entropy_cost=1e-3,
                                num_envs=2048, batch_size=512, seed=3)),
    "hopper": ("sac", dict(_SAC_COMMON, num_timesteps=6_553_600, num_evals=20, reward_scaling=30, batch_size=512,
                           grad_updates_per_step=64, seed=1)),
    "walker2d": ("sac", dict(_SAC_COMMON, num_timesteps=7_864_320, num_evals=20, reward_scaling=5, batch_size=128,
                             grad_updates_per_step=32, seed=1)),
    # Not in Brax's table: a small task for a CPU smoke run (ant's PPO settings at a toy size).
    "inverted_pendulum": ("ppo", dict(_PPO_COMMON, num_timesteps=2_000_000, num_evals=5, reward_scaling=10,
                                      unroll_length=5, num_updates_per_batch=4, discounting=0.97,
                                      entropy_cost=1e-2, num_envs=2048, batch_size=1024, seed=1)),
}


def dmc_task(env: str) -> str | None:
    """Playground's name of a `dmc/<task>` env (e.g. CheetahRun), else None."""
    return ENVS[env].task if env in names("dmc") else None


def peers_of(env: str) -> list[str]:
    """The agents a peer run of env is: Brax's published one, or on DM Control both of Playground's."""
    return ["sac", "ppo"] if dmc_task(env) else [PEER_SETTINGS[env][0]]


def playground_settings(task: str, agent: str) -> dict:
    """Playground's published Brax config of `agent` on DMC task `task`, as train kwargs."""
    from pddpg_jax.sources import dmc  # noqa: F401  imports Playground quietly (its warp notes)
    from mujoco_playground.config import dm_control_suite_params as params
    return {"sac": params.brax_sac_config, "ppo": params.brax_ppo_config}[agent](task).to_dict()


def ppo_within(settings: dict) -> dict:
    """PPO's settings refitted to stop at the training step nearest num_timesteps. Brax's PPO runs at least
    one training step (batch x unroll x minibatches env steps: 983,040 on Playground's DMC config) in each
    of num_resets_per_eval epochs per evaluation, so Playground's 10 x 9 would run 88M env steps for a
    budget of 1M. Where the budget needs it: that many training steps (give or take one), fewer evaluations,
    each after one epoch (still followed by Playground's env reset); the learner's own settings untouched."""
    per_step = settings["batch_size"] * settings["unroll_length"] * settings["num_minibatches"] * \
        settings.get("action_repeat", 1)
    steps = max(round(settings["num_timesteps"] / per_step), 1)  # the training steps nearest the budget
    resets, evals_after = max(settings.get("num_resets_per_eval", 0), 1), max(settings.get("num_evals", 1) - 1, 1)
    if steps >= resets * evals_after:
        return settings
    # each evaluation after a whole number of training steps: the most evaluations (up to its own) that keep
    # the run within one training step of `steps`
    evals_after = max(e for e in range(1, min(evals_after, steps) + 1) if e * -(-steps // e) <= steps + 1)
    return dict(settings, num_timesteps=steps * per_step, num_evals=evals_after + 1, num_resets_per_eval=1)


def one_device_shim(x, devices):
    """jax.device_put_replicated(x, devices) as JAX had it: each leaf stacked len(devices) times."""
    return jax.tree.map(lambda a: jax.device_put(jnp.stack([jnp.asarray(a)] * len(devices))), x)


def peer_settings(env: str, timesteps: int | None, scale: float, small: bool, agent: str | None = None
                  ) -> tuple[str, dict]:
    """(agent, Brax train kwargs) for env (agent: one of peers_of(env), default the first); `small`
    shrinks the batch shapes for a CPU smoke run."""
    agent = agent or peers_of(env)[0]
    task = dmc_task(env)
    settings = playground_settings(task, agent) if task else PEER_SETTINGS[env][1]
    settings = dict(settings, num_timesteps=timesteps or int(settings["num_timesteps"] * scale))
    if small:
        settings.update(num_envs=16, batch_size=16 if agent == "ppo" else 32, num_evals=2, num_eval_envs=4)
        settings.update(dict(num_minibatches=2, unroll_length=8, num_updates_per_batch=2) if agent == "ppo" else
                        dict(min_replay_size=256, max_replay_size=8192, grad_updates_per_step=1))
    return agent, ppo_within(settings) if agent == "ppo" and timesteps else settings


def train_kwargs(agent: str, settings: dict, dmc: bool) -> dict:
    """`settings` as Brax's train function of `agent` takes them: Playground's network options built into
    its network_factory (as Playground's training does), keys this Brax's trainer lacks dropped (its SAC
    has no num_resets_per_eval), and on DM Control Playground's training wrapper."""
    import functools
    import inspect

    from brax.training.agents.ppo import networks as ppo_networks, train as ppo
    from brax.training.agents.sac import networks as sac_networks, train as sac
    train = {"ppo": ppo.train, "sac": sac.train}[agent]
    kwargs = dict(settings)
    if "network_factory" in kwargs:
        make = {"ppo": ppo_networks.make_ppo_networks, "sac": sac_networks.make_sac_networks}[agent]
        kwargs["network_factory"] = functools.partial(make, **kwargs["network_factory"])
    if dmc:
        from mujoco_playground import wrapper
        kwargs["wrap_env_fn"] = wrapper.wrap_for_brax_training
    accepted = inspect.signature(train).parameters
    return {k: v for k, v in kwargs.items() if k in accepted}


def run_peer(env_name: str, agent: str, settings: dict, record) -> None:
    from brax.training.agents.ppo import train as ppo
    from brax.training.agents.sac import train as sac
    jax.device_put_replicated = one_device_shim  # removed from JAX; Brax's trainers still call it
    task = dmc_task(env_name)
    if task:
        from pddpg_jax.sources import dmc
        env = dmc.load(task)
    else:
        from brax import envs
        env = envs.get_environment(env_name, backend="mjx")
    t0 = time.perf_counter()
    train = {"ppo": ppo.train, "sac": sac.train}[agent]
    train(environment=env, progress_fn=lambda steps, m: record(int(steps), time.perf_counter() - t0,
                                                               float(m["eval/episode_reward"])),
          **train_kwargs(agent, settings, dmc=bool(task)))


def run_pddpg(env_name: str, overrides: list[str], timesteps: int | None, record, seconds: float = float("inf"),
              seed: int | None = None) -> None:
    """Our defaults for the env, evaluated per the config and when stopped: after the step budget or
    once `seconds` of wall-clock have passed, whichever comes first."""
    from pddpg_jax import runner
    from pddpg_jax.cli_config import parse
    from pddpg_jax.train import make_trainer, run_keys
    extra = [f"train.total_steps={timesteps}"] * bool(timesteps) + [f"seed={seed}"] * (seed is not None)
    cfg, _, _, _ = parse([f"env={env_name}", *overrides, *extra])
    t0 = time.perf_counter()
    programs = runner.jit_programs(make_trainer(cfg))
    k_init, k_eval = run_keys(jax.random.PRNGKey(cfg.seed))

    def evaluated(chunk: runner.Chunk):
        if chunk.evaluated:
            record(chunk.steps, float(chunk.metrics["wall_time"]), float(chunk.metrics["eval_return"]))

    loop = runner.Loop(cfg, programs.run_chunk, programs.evaluate, k_eval, sinks=[evaluated], t0=t0,
                       deadline=t0 + seconds, evaluate_at_deadline=True)
    _, end = loop.run(programs.init(k_init))
    if end.kind == "nonfinite":
        raise RuntimeError(f"{env_name}: non-finite loss or parameters at env step {end.steps:,}")


def plot(out: str, env: str, rows: list[dict]) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for i, agent in enumerate(dict.fromkeys(r["agent"] for r in rows)):
        for j, seed in enumerate(dict.fromkeys(r.get("seed") for r in rows if r["agent"] == agent)):  # a line a seed
            mine = [r for r in rows if r["agent"] == agent and r.get("seed") == seed]
            for ax, x in zip(axes, ("seconds", "env_steps")):
                ax.plot([r[x] for r in mine], [r["eval_return"] for r in mine], marker="o", color=f"C{i}",
                        alpha=0.8, label=None if j else agent)
    for ax, label in zip(axes, ("wall-clock (s, compilation included)", "env steps")):
        ax.set_xlabel(label)
        ax.set_ylabel("eval return")
        ax.grid(alpha=0.3)
    axes[0].legend()
    fig.suptitle(env)
    fig.tight_layout()
    fig.savefig(os.path.join(out, f"{env.replace('/', '_')}.png"), dpi=120)
    plt.close(fig)


def finals(rows: list[dict]) -> list[dict]:
    """Each seed's last evaluation, in the order the seeds ran (rows without a seed are one run)."""
    return list({r.get("seed"): r for r in rows}.values())


def summary_lines(rows: list[dict]) -> list[str]:
    """One table row per (env, agent): the final eval return (over seeds: their median [95% order-statistic
    interval], which covers on bimodal returns where a mean's t interval does not, and their mean), the
    best evaluation of any seed, and env steps and seconds at the end (over seeds: the mean)."""
    from pddpg_jax import stats
    lines = ["| env | agent | seeds | final eval return (median [95% CI]; mean) | best | env steps | seconds |",
             "|---" * 7 + "|"]
    for env, agent in dict.fromkeys((r["env"], r["agent"]) for r in rows):
        mine = [r for r in rows if (r["env"], r["agent"]) == (env, agent)]
        ends = finals(mine)
        returns = np.array([r["eval_return"] for r in ends], np.float64)
        lines.append(f"| {env} | {agent} | {len(ends)} | {stats.median_and_mean(returns)} | {max(r['eval_return'] for r in mine):.1f} | "
                     f"{round(sum(r['env_steps'] for r in ends) / len(ends)):,} | "
                     f"{sum(r['seconds'] for r in ends) / len(ends):.0f} |")
    return lines


def seconds_arg(value: str) -> str:
    """--pddpg-seconds: 'peer' or a number of seconds > 0."""
    try:
        ok = value == "peer" or float(value) > 0
    except ValueError:
        ok = False
    if not ok:
        raise argparse.ArgumentTypeError(f"{value!r}: give seconds > 0 or 'peer'")
    return value


def goal_lines(rows: list[dict]) -> list[str]:
    """Per env, the issue's goal against its peer: PPO's final return reached by PDDPG within half
    PPO's wall-clock; SAC's final return beaten by PDDPG's last evaluation within SAC's wall-clock.
    With several seeds, the first seed's runs race."""
    lines = ["| env | peer final (s) | goal | PDDPG | met |", "|---|---|---|---|---|"]
    rows = [r for r in rows if r.get("seed") == rows[0].get("seed")] if rows else rows
    for env, who in dict.fromkeys((r["env"], r["agent"]) for r in rows if r["agent"] != "pddpg"):
        peer = [r for r in rows if r["env"] == env and r["agent"] == who]
        ours = [r for r in rows if r["env"] == env and r["agent"] == "pddpg"]
        if not ours:
            continue
        agent, target, limit = peer[-1]["agent"], peer[-1]["eval_return"], peer[-1]["seconds"]
        if agent == "ppo":
            goal = f"return >= {target:.1f} by {limit / 2:.0f} s"
            first = next((r for r in ours if r["eval_return"] >= target), None)
            result = f"first >= {target:.1f} at {first['seconds']:.0f} s" if first else \
                f"never (best {max(r['eval_return'] for r in ours):.1f}, last at {ours[-1]['seconds']:.0f} s)"
            met = first is not None and first["seconds"] <= limit / 2
        else:
            goal = f"return > {target:.1f} at {limit:.0f} s"
            within = [r for r in ours if r["seconds"] <= limit]
            result = f"{within[-1]['eval_return']:.1f} at {within[-1]['seconds']:.0f} s" if within else "no evaluation"
            met = bool(within) and within[-1]["eval_return"] > target
        lines.append(f"| {env} | {agent} {target:.1f} ({limit:.0f}) | {goal} | {result} | {'yes' if met else 'no'} |")
    return lines


def main(argv=None) -> int:
    p = guard.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--envs", nargs="+", default=["ant", "humanoid", "halfcheetah", "hopper", "walker2d"],
                   choices=sorted(PEER_SETTINGS) + list(names("dmc")), metavar="ENV",
                   help="Brax envs (" + ", ".join(sorted(PEER_SETTINGS)) + ") or dmc/<task>")
    p.add_argument("--agents", nargs="+", default=["peer", "pddpg"], choices=["peer", "sac", "ppo", "pddpg"],
                   help="peer: Brax's PPO or SAC, whichever Brax publishes settings of for the env "
                        "(on dmc/<task>: both, with Playground's settings); sac, ppo: that peer only")
    p.add_argument("--timesteps", type=int, default=None, help="env steps for every agent (default: the peer's)")
    p.add_argument("--scale", type=float, default=1.0, help="multiplies the published env steps (both agents)")
    p.add_argument("--small", action="store_true", help="toy batch shapes for a CPU smoke run")
    p.add_argument("--seeds", nargs="+", type=int, default=[None], metavar="SEED",
                   help="run every agent once per seed, seed by seed (default: the peer's published seed and "
                        "our config's); a peer's seed is its `seed` setting, ours `seed=`")
    p.add_argument("--pddpg", nargs="*", default=[], help="overrides for PDDPG, e.g. noise=gaussian")
    p.add_argument("--pddpg-seconds", default="inf", type=seconds_arg,
                   help="stop PDDPG after this much wall-clock; 'peer': the wall-clock of the env's peer run")
    p.add_argument("--out", required=True)
    args = p.parse_args(argv)
    for problem in filter(None, map(missing_extra, args.envs)):  # one line naming the pip command, no traceback
        p.error(problem)
    for env, who in ((env, who) for env in args.envs for who in args.agents if who in ("sac", "ppo")):
        if who not in peers_of(env):
            p.error(f"--agents {who}: {env}'s peer is {' and '.join(peers_of(env))} (valid: peer, "
                    f"{', '.join(peers_of(env))}, pddpg)")

    os.makedirs(args.out, exist_ok=True)
    lines = report.header("bench_peers", "eval return against wall-clock (compilation included) and env steps")
    print("\n".join(lines), flush=True)
    rows: list[dict] = []
    with open(os.path.join(args.out, "curves.jsonl"), "a") as log:
        for env, seed in ((env, seed) for env in args.envs for seed in args.seeds):
            for agent in [a for who in args.agents for a in (peers_of(env) if who == "peer" else [who])]:
                if agent != "pddpg":
                    _, settings = peer_settings(env, args.timesteps, args.scale, args.small, agent)
                    settings = settings if seed is None else dict(settings, seed=seed)
                    budget = settings["num_timesteps"]
                    what = f"- {env} {agent}: brax.training.agents.{agent}.train({settings})"
                else:  # the peer's (scaled) budget, unless --timesteps says otherwise
                    budget = peer_settings(env, args.timesteps, args.scale, False)[1]["num_timesteps"]
                    stop = f" (stopped after {args.pddpg_seconds} seconds)" if args.pddpg_seconds != "inf" else ""
                    what = f"- {env} pddpg: env={env} train.total_steps={budget} {' '.join(args.pddpg)}{stop}"
                if seed == args.seeds[0]:  # one line per agent: its seeds differ in `seed` only
                    lines.append(what)

                def record(steps, seconds, value, env=env, agent=agent, seed=seed):
                    row = {"env": env, "agent": agent, "seed": seed, "env_steps": steps, "seconds": round(seconds, 2),
                           "eval_return": value, "budget": budget}
                    rows.append(row)
                    log.write(json.dumps(row) + "\n")
                    log.flush()
                    print(row, flush=True)
                if agent != "pddpg":
                    run_peer(env, agent, settings, record)
                else:
                    peer_seconds = [r["seconds"] for r in rows if r["env"] == env and r["agent"] != "pddpg"
                                    and r["seed"] == seed]
                    seconds = (peer_seconds or [float("inf")])[-1] if args.pddpg_seconds == "peer" \
                        else float(args.pddpg_seconds)
                    run_pddpg(env, args.pddpg, budget, record, seconds, seed)
                # after every run, so that a job stopped by its time limit keeps the runs it finished
                summary = [*summary_lines(rows), "", *goal_lines(rows)]
                report.write(os.path.join(args.out, "peers.md"), [*lines, "", *summary])
                plot(args.out, env, [r for r in rows if r["env"] == env])
    print("\n".join(summary))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

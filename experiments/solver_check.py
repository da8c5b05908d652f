"""How far cheaper MJX constraint-solver settings move an env's physics: is it still the same task?

Brax keeps halfcheetah's XML solver (Newton, 4 iterations, 50 line-search steps); ant's settings
(1 iteration, 4 line-search steps, `env.solver_iterations` / `env.ls_iterations`) make its step
about 8.5x cheaper on a GPU (results/env_step.md). Under uniform random actions in [-1, 1], from
the own-solver env's initial states:

- one-step error: along the own-solver trajectory, the cheaper env also steps from every visited
  state with the same action; ||obs' - obs'_cheap|| / ||obs' - obs|| (the error against the size
  of the step itself) and |r - r_cheap| / sd(r), median, 95th percentile and max over the states;
- rollouts: both envs rolled on their own under the same actions; return (rewards summed until
  the first termination: hopper and walker2d end when they fall), mean forward velocity, and how
  far apart the two are (two-sample z of the means; paired difference, since envs share starts
  and actions), over the envs whose simulation stayed finite in both; and how many envs went
  non-finite, or (planar models) somersaulted, in each: signs of a solver that adds energy;
- wall time (compile and per vectorised step; on a CPU just for information).

    python experiments/solver_check.py --env halfcheetah --solver 1 4 --num-envs 32 --steps 200 --out /tmp/solver_check.md
"""
from __future__ import annotations

from pddpg_jax import guard  # first: a bad environment (MUJOCO_GL) is one line, not a traceback

import time

import jax
import jax.numpy as jnp
import numpy as np

import report
from pddpg_jax.envs import make_env


def fresh(state):
    """A state whose dicts are its own: Brax envs update state.metrics in place, so two steps from
    one state would otherwise share (and overwrite) one metrics dict."""
    return state.replace(metrics=dict(state.metrics), info=dict(state.info))


def x_velocity(state) -> jax.Array:
    return state.metrics.get("x_velocity", jnp.zeros_like(state.reward))


def initial_states(env, seed: int, num_envs: int):
    # jitted: an unjitted vmap of an MJX reset runs op by op, hundreds of tiny compiles
    return jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(seed), num_envs))


def random_actions(env, seed: int, steps: int, num_envs: int) -> jax.Array:
    key = jax.random.fold_in(jax.random.PRNGKey(seed), 1)  # not the reset's key
    return jax.random.uniform(key, (steps, num_envs, env.action_size), minval=-1.0, maxval=1.0)


# qpos index of the root's pitch in the planar models: a full turn of it is a somersault
ROOT_PITCH = {"halfcheetah": 2, "hopper": 2, "walker2d": 2}


def rollout(env, state, actions, pitch: int | None = None):
    """Per step (steps, num_envs) of `env` rolled under `actions`: reward, x velocity, done, the
    largest |joint velocity| and the root's pitch (qpos[pitch]; 0 without one)."""
    step = jax.vmap(env.step)

    def body(s, a):
        n = step(fresh(s), a)
        q, qd = n.pipeline_state.qpos, n.pipeline_state.qvel
        return n, (n.reward, x_velocity(n), n.done, jnp.abs(qd).max(axis=-1),
                   q[:, pitch] if pitch is not None else jnp.zeros_like(n.reward))
    return jax.lax.scan(body, state, actions)[1]


def one_step(own, cheap, state, actions):
    """Along own's trajectory: at every visited state, both envs' step from that state (same action)."""
    step_own, step_cheap = jax.vmap(own.step), jax.vmap(cheap.step)

    def body(s, a):
        n, c = step_own(fresh(s), a), step_cheap(fresh(s), a)
        return n, dict(obs=s.obs, next=n.obs, next_cheap=c.obs, reward=n.reward, reward_cheap=c.reward,
                       xvel=x_velocity(n), xvel_cheap=x_velocity(c), done=n.done)
    return jax.lax.scan(body, state, actions)[1]


def timed(fn, *args):
    """fn's output, compile seconds and run seconds (compiled ahead, so the run holds no compile)."""
    t0 = time.perf_counter()
    compiled = jax.jit(fn).lower(*args).compile()
    t1 = time.perf_counter()
    out = jax.block_until_ready(compiled(*args))
    return jax.device_get(out), t1 - t0, time.perf_counter() - t1


def alive(done: np.ndarray) -> np.ndarray:
    """(steps, num_envs) mask of steps taken before the episode's first termination (its last step included)."""
    before = np.cumsum(np.asarray(done) > 0, axis=0) - (np.asarray(done) > 0)
    return before == 0


def quantiles(x: np.ndarray) -> tuple[float, float, float]:
    """Median, 95th percentile and max: constraints are active in few states of some models, whose
    errors only the max shows."""
    return float(np.median(x)), float(np.percentile(x, 95)), float(np.max(x))


def one_step_errors(out: dict) -> dict:
    """quantiles() of the cheap env's one-step error, over the states before termination."""
    mask = alive(out["done"])
    step = np.linalg.norm(out["next"] - out["obs"], axis=-1)[mask]
    gap = np.linalg.norm(out["next"] - out["next_cheap"], axis=-1)[mask]
    scalar = lambda k: quantiles(np.abs(out[k] - out[k + "_cheap"])[mask] / max(out[k][mask].std(), 1e-12))
    return {"obs": quantiles(gap / np.maximum(step, 1e-12)),  # 0/0 (a state that did not move) counts as 0
            "reward": scalar("reward"), "xvel": scalar("xvel"), "states": int(mask.sum())}


def episode_stats(reward, xvel, done, qvel_max, pitch) -> dict:
    """Per env, over the steps until the first termination: return, mean x velocity, length, the
    largest |joint velocity|, the root's largest |pitch| in turns, and whether all stayed finite
    (a solver that adds energy can blow a simulation up to NaN)."""
    mask = alive(done)
    length = mask.sum(axis=0)
    peak = lambda x: np.nanmax(np.where(mask, np.abs(x), 0.0), axis=0)  # up to the NaN, if any
    return {"return": np.where(mask, reward, 0).sum(axis=0), "xvel": np.where(mask, xvel, 0).sum(axis=0) / length,
            "length": length, "qvel_max": peak(qvel_max), "turns": peak(pitch) / (2 * np.pi),
            "finite": np.isfinite(np.where(mask, reward + qvel_max, 0)).all(axis=0)}


def compare(a: np.ndarray, b: np.ndarray) -> dict:
    """Means and sds of a and b, the two-sample z of their means and the paired difference (mean, its se)."""
    n, diff = len(a), a - b
    se = np.sqrt((a.var(ddof=1) + b.var(ddof=1)) / n)
    gap = float(a.mean() - b.mean())
    z = gap / se if se > 0 else (0.0 if gap == 0 else float("inf"))
    return {"mean": (float(a.mean()), float(b.mean())), "sd": (float(a.std(ddof=1)), float(b.std(ddof=1))),
            "z": float(z), "paired": (float(diff.mean()), float(diff.std(ddof=1) / np.sqrt(n)))}


def layout(env):
    """The tree structure and leaf shapes of env's state. The cheap env steps own's states, so the
    two must agree; their sys trees differ (the solver settings are static fields in them)."""
    t = jax.eval_shape(env.reset, jax.random.PRNGKey(0))
    return jax.tree.structure(t), [(x.shape, x.dtype) for x in jax.tree.leaves(t)]


def check(name: str, iterations: int, ls_iterations: int, num_envs: int, steps: int, seed: int = 0) -> dict:
    """Every number of the report for env `name`: own solver against (iterations, ls_iterations)."""
    own, cheap = make_env(name, "mjx"), make_env(name, "mjx", iterations, ls_iterations)
    assert layout(own) == layout(cheap), f"{name}: the two envs' states differ in layout"
    state = initial_states(own, seed, num_envs)
    actions = random_actions(own, seed, steps, num_envs)
    steps_out, _, _ = timed(lambda s, a: one_step(own, cheap, s, a), state, actions)
    pitch = ROOT_PITCH.get(name)
    runs = {k: timed(lambda s, a, e=e: rollout(e, s, a, pitch), state, actions)
            for k, e in (("own", own), ("cheap", cheap))}
    stats = {k: episode_stats(*out) for k, (out, _, _) in runs.items()}
    ok = stats["own"]["finite"] & stats["cheap"]["finite"]  # envs compared: finite on both sides
    opt = lambda e: (int(e.sys.opt.iterations), int(e.sys.opt.ls_iterations))  # sys.opt is what MJX runs
    return {"env": name, "num_envs": num_envs, "steps": steps, "seed": seed,
            "solver": {"own": opt(own), "cheap": opt(cheap)}, "one_step": one_step_errors(steps_out),
            "rollout": {q: compare(stats["own"][q][ok], stats["cheap"][q][ok])
                        for q in ("return", "xvel", "length", "qvel_max")},
            "counts": {k: {"non-finite": int((~st["finite"]).sum()), "turned": int((st["turns"] > 1).sum())}
                       for k, st in stats.items()}, "compared": int(ok.sum()), "pitch": pitch is not None,
            "time": {k: (compile_s, 1e3 * run_s / steps) for k, (_, compile_s, run_s) in runs.items()},
            "terminates": bool(any((s["length"] < steps).any() for s in stats.values()))}


def lines(r: dict) -> list[str]:
    """Markdown tables of one check."""
    (oi, ol), (ci, cl) = r["solver"]["own"], r["solver"]["cheap"]
    own, cheap = f"own ({oi} iter, {ol} ls)", f"cheaper ({ci} iter, {cl} ls)"
    e = r["one_step"]
    out = [f"### {r['env']}: {r['num_envs']} envs, {r['steps']} steps, seed {r['seed']}", "",
           f"One-step error of the {cheap} solver from the {own} trajectory's states ({e['states']} states"
           + (", before termination" if r["terminates"] else "") + "):", "",
           "| error | median | 95th percentile | max |", "|---|---|---|---|",
           "| ‖obs' − obs'_cheap‖ / ‖obs' − obs‖ | {:.3g} | {:.3g} | {:.3g} |".format(*e["obs"]),
           "| \\|r − r_cheap\\| / sd(r) | {:.3g} | {:.3g} | {:.3g} |".format(*e["reward"])]
    moves = r["rollout"]["xvel"]["sd"][0] > 0  # envs without an x velocity metric (reacher) report 0
    if moves:
        out.append("| \\|v_x − v_x,cheap\\| / sd(v_x) | {:.3g} | {:.3g} | {:.3g} |".format(*e["xvel"]))
    rows = [("return", "return")] + ([("xvel", "mean forward velocity")] if moves else [])
    if r["terminates"]:
        rows.append(("length", "episode length (steps)"))
    rows.append(("qvel_max", "largest \\|joint velocity\\| in the episode"))
    out += ["", f"Independent rollouts, same starts and actions (mean ± sd over the {r['compared']} of "
            f"{r['num_envs']} envs that stayed finite in both):", "",
            f"| quantity | {own} | {cheap} | z of the difference of means "
            "| paired difference (own − cheaper) ± se |",
            "|---|---|---|---|---|"]
    for key, label in rows:
        c = r["rollout"][key]
        out.append(f"| {label} | {c['mean'][0]:.3g} ± {c['sd'][0]:.3g} | {c['mean'][1]:.3g} ± {c['sd'][1]:.3g} "
                   f"| {c['z']:+.2f} | {c['paired'][0]:+.3g} ± {c['paired'][1]:.3g} |")
    n = r["counts"]
    count_rows = [("non-finite", "envs whose simulation went non-finite (NaN)")]
    count_rows += [("turned", "envs whose root turned a full somersault (\\|pitch\\| > 2π)")] if r["pitch"] else []
    for key, label in count_rows:
        out.append(f"| {label} | {n['own'][key]} of {r['num_envs']} | {n['cheap'][key]} of {r['num_envs']} | | |")
    t = r["time"]
    out += ["", f"| wall time ({jax.default_backend()}) | {own} | {cheap} |", "|---|---|---|",
            f"| compile (s) | {t['own'][0]:.1f} | {t['cheap'][0]:.1f} |",
            f"| ms per vectorised step ({r['num_envs']} envs) | {t['own'][1]:.2f} | {t['cheap'][1]:.2f} |", ""]
    return out


def main():
    p = guard.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--env", nargs="+", default=["halfcheetah"])
    p.add_argument("--solver", nargs=2, type=int, default=[1, 4], metavar=("ITER", "LS"))
    p.add_argument("--num-envs", type=int, default=32)
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", help="markdown report path")
    args = p.parse_args()
    out = report.header("MJX solver check", "uniform random actions in [-1, 1]; the cheaper env steps from "
                        "the own env's states (one-step) and then on its own (rollouts)")
    print("\n".join(out))
    for name in args.env:
        new = lines(check(name, *args.solver, args.num_envs, args.steps, args.seed))
        print("\n".join(new), flush=True)
        out += new
        report.write(args.out, out)  # after every env, so a long run leaves what it has


if __name__ == "__main__":
    main()

"""The XLA update against the fused (Pallas) update, side by side in one process, at real shapes.

Shape sets (--shapes):
  mjx_default  one run: batch 4,096, 256x256 LayerNorm networks, the action at the critic's input,
               the actor after the critic step (ant's 27 observations, 8 actions)
  paper_grid   80 vmapped runs (the grid program), each batch 64, 64x64 LayerNorm, baselines' learner:
               the action after the first layer, both gradients from the batch's starting critic,
               critic L2 (halfcheetah's 17 observations, 6 actions)

For each set it times agent.update alone on a fixed batch, --repeats updates in one jitted loop (the
median of --timings calls): the XLA reference, and the fused update at each --rows (batch rows per
program of the gradient kernels) and --num-warps (Triton warps per program); it counts the kernels one update compiles to (bench_update's
count; a Pallas kernel is one custom-call), and checks that both give the same update from the same
state: at float32 matrix products to the tests' tolerances (tests/test_fused.py), and, for the
record, the largest deviations at the default precision (TF32 on an H100, in cuBLAS and in Triton).
A program that fails to compile (a Triton limit) is reported, not fatal.

    python experiments/bench_fused.py --out experiments/results/fused.md
    python experiments/bench_fused.py --rows 16 32 64 128 --num-warps 4 8 --out experiments/results/fused.md
    python experiments/bench_fused.py --quick           # tiny CPU smoke run (interpret mode)
    python experiments/bench_fused.py --shapes paper_grid --runs 4 --check-only   # the check alone, 4 runs
"""
from __future__ import annotations

from pddpg_jax import guard  # first: a bad environment (MUJOCO_GL) is one line, not a traceback

import argparse
import time
import traceback

import jax
import jax.numpy as jnp
import numpy as np

import bench_update
import report
import pddpg_jax as pj
from pddpg_jax import agent as agent_lib
from pddpg_jax.experimental import fused
from pddpg_jax.experimental.fused import kernels
from pddpg_jax.networks import make_networks

SHAPES = {
    "mjx_default": dict(runs=1, batch=4096, hidden=(256, 256), obs=27, action=8, agent={}),
    "paper_grid": dict(runs=80, batch=64, hidden=(64, 64), obs=17, action=6,
                       agent=dict(critic_action_layer=1, actor_after_critic=False, critic_l2=0.01, gamma=0.99,
                                  tau=0.01, actor_lr=1e-4, critic_lr=1e-3)),
}
QUICK = {"mjx_default": dict(runs=1, batch=128, hidden=(32, 32)), "paper_grid": dict(runs=3, batch=32, hidden=(16, 16))}


def make_config(shape: dict, precision: str = "default"):
    return pj.Config(env="fast", agent=pj.AgentConfig(actor_hidden=shape["hidden"], critic_hidden=shape["hidden"],
                                                      matmul_precision=precision, **shape["agent"]))


def bump(params, key):
    """params + N(0, 0.3^2) noise: away from LayerNorm's 1 and 0 and the near-zero last layers."""
    leaves, tree = jax.tree.flatten(params)
    keys = jax.random.split(key, len(leaves))
    return jax.tree.unflatten(tree, [x + 0.3 * jax.random.normal(k, x.shape) for x, k in zip(leaves, keys)])


def make_inputs(shape: dict, cfg, key):
    """(agent state, batch, IS weights, hyperparameters), each with a leading runs axis if runs > 1:
    parameters moved off their init (so every term matters) and a random batch."""
    nets = make_networks(cfg, shape["action"])
    hp = pj.hyperparams(cfg)

    def one(key):
        k_init, k_bump, k_obs, k_act, k_rew, k_next, k_term, k_w = jax.random.split(key, 8)
        state = agent_lib.init(k_init, cfg, hp, nets, shape["obs"], shape["action"])
        ks = jax.random.split(k_bump, 4)
        state = state.replace(actor=bump(state.actor, ks[0]), critic=bump(state.critic, ks[1]),
                              target_actor=bump(state.actor, ks[2]), target_critic=bump(state.critic, ks[3]))
        b, o, a = shape["batch"], shape["obs"], shape["action"]
        batch = {"obs": jax.random.normal(k_obs, (b, o)), "action": jax.random.uniform(k_act, (b, a), minval=-1, maxval=1),
                 "reward": jax.random.normal(k_rew, (b,)), "next_obs": jax.random.normal(k_next, (b, o)),
                 "terminated": (jax.random.uniform(k_term, (b,)) < 0.05).astype(jnp.float32)}
        weights = jax.random.uniform(k_w, (b,), minval=0.1, maxval=1.0)
        return state, batch, weights, hp

    if shape["runs"] == 1:
        return jax.jit(one)(key), nets
    return jax.jit(jax.vmap(one))(jax.random.split(key, shape["runs"])), nets


def update_fn(impl: str, cfg, nets, runs: int, rows: int | None, packed: bool = False):
    """update(state, batch, weights, hp) -> (state, |td|, metrics) of one implementation, vmapped over runs;
    the fused one on an AgentState, or with `packed` on the PackedAgent the fused learner keeps."""
    if impl == "xla":
        step = lambda s, b, w, h: agent_lib.update(s, b, w, cfg, h, nets)  # noqa: E731
    elif packed:
        step = lambda s, b, w, h: fused.update_packed(s, b, w, cfg, h, rows_per_program=rows)  # noqa: E731
    else:
        step = lambda s, b, w, h: fused.update(s, b, w, cfg, h, rows_per_program=rows)  # noqa: E731
    return step if runs == 1 else jax.vmap(step)


def loop_program(step, repeats: int):
    """`repeats` updates on the fixed batch in one device loop: the agent state is carried."""
    def run(state, batch, weights, hp):
        return jax.lax.fori_loop(0, repeats, lambda i, s: step(s, batch, weights, hp)[0], state)
    return jax.jit(run, donate_argnums=0)


def time_program(compiled, inputs, timings: int) -> float:
    state, batch, weights, hp = inputs
    state = jax.tree.map(jnp.copy, state)
    state = jax.block_until_ready(compiled(state, batch, weights, hp))  # warm-up
    times = []
    for _ in range(timings):
        t0 = time.perf_counter()
        state = jax.block_until_ready(compiled(state, batch, weights, hp))
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def deviations(got, want, start) -> dict:
    """The largest deviations of the fused update from the XLA one, each relative to its leaf's
    largest magnitude (as tests/test_fused.py measures them): 'moves' of the four networks from
    `start`, Adam's 'moments', 'td' (|TD| per item) and 'metrics'."""
    def worst(a, b):
        out = 0.0
        for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
            x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
            if y.size:
                out = max(out, float(np.max(np.abs(x - y))) / max(float(np.max(np.abs(y))), 1e-30))
        return out
    nets = ("actor", "critic", "target_actor", "target_critic")
    moved = lambda s: [jax.tree.map(jnp.subtract, getattr(s, n), getattr(start, n)) for n in nets]  # noqa: E731
    return {"moves": worst(moved(got[0]), moved(want[0])),
            "moments": worst((got[0].actor_opt, got[0].critic_opt), (want[0].actor_opt, want[0].critic_opt)),
            "td": worst(got[1], want[1]), "metrics": worst(got[2], want[2])}


TOLERANCES = {"moves": 1e-2, "moments": 1e-4, "td": 1e-4, "metrics": 1e-4}  # tests/test_fused.py's
# The verdict rests on the gradients (Adam's moments after one step are 0.1 g and 0.001 g^2), the TD errors and
# the metrics. MOVES: the first Adam step moves a weight by lr g / (|g| + eps), so a gradient that cancels to
# |g| < eps (LayerNorm's gradients do: it ignores a pre-activation's scale and mean) moves by lr g / eps, and a
# rounding difference of 1e-9 in g moves it by 10% of lr. Over 80 runs the largest such difference grows:
# on this CPU, the paper grid's shapes at 4 runs gave moves 3.0e-04 and at 80 runs 4.6e-02 with moments 7.4e-07
# (experiments/results/fused.md); so moves is reported, not judged, here.
VERDICT = ("moments", "td", "metrics")


def agreement(shape: dict, rows: int, key) -> list[str]:
    """One update of each implementation from the same state, at float32 and default precision."""
    lines = []
    for precision in ("float32", "default"):
        cfg = make_config(shape, precision)
        (inputs, nets) = make_inputs(shape, cfg, key)
        results = {impl: jax.jit(update_fn(impl, cfg, nets, shape["runs"], rows))(*inputs) for impl in ("xla", "fused")}
        dev = deviations(results["fused"], results["xla"], inputs[0])
        text = ", ".join(f"{k} {v:.1e}" for k, v in dev.items())
        if precision == "float32":
            ok = all(dev[k] <= TOLERANCES[k] for k in VERDICT)
            lines.append(f"- float32 matmuls: {'AGREE' if ok else 'DISAGREE'} (on "
                         + ", ".join(f"{k} {TOLERANCES[k]:g}" for k in VERDICT) + f"; moves {TOLERANCES['moves']:g} "
                         + f"{'met' if dev['moves'] <= TOLERANCES['moves'] else 'not met'}, see MOVES): {text}")
        else:
            lines.append(f"- default precision (TF32 on an H100): {text}")
    return lines


def main():
    p = guard.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--shapes", nargs="+", default=list(SHAPES), choices=list(SHAPES))
    p.add_argument("--rows", nargs="+", type=int, default=[None],  # None: by width (kernels.tiling)
                   help="batch rows per program of the fused gradient kernels (powers of two >= 16)")
    p.add_argument("--num-warps", nargs="+", type=int, default=[kernels.NUM_WARPS],
                   help="Triton warps per program of every fused kernel")
    p.add_argument("--repeats", type=int, default=200, help="updates per timed call")
    p.add_argument("--timings", type=int, default=5, help="timed calls per program (the median is reported)")
    p.add_argument("--no-check", action="store_true", help="skip the agreement check")
    p.add_argument("--quick", action="store_true", help="tiny sizes (CPU smoke test, interpret mode)")
    p.add_argument("--runs", type=int, default=None, help="vmapped runs of every shape set (default: its own)")
    p.add_argument("--check-only", action="store_true", help="the agreement check alone, no timings")
    p.add_argument("--out", default=None)
    args = p.parse_args()
    shapes = {name: dict(SHAPES[name], **(QUICK[name] if args.quick else {})) for name in args.shapes}
    for shape in shapes.values():
        shape["runs"] = args.runs or shape["runs"]
    if args.quick:
        args.repeats, args.timings = 2, 1

    lines = report.header("bench_fused", f"{args.repeats} updates per timed call, median of {args.timings}; "
                          f"fused rows per program: {args.rows}, warps: {args.num_warps}; interpret mode: {kernels._interpret()}")
    print("\n".join(lines), flush=True)
    table = ["| shapes | update | ms per update | vs xla | kernels per update (approx.) | compile s |",
             "|---|---|---|---|---|---|"]
    checks = []
    key = jax.random.PRNGKey(0)
    for name, shape in shapes.items():
        cfg = make_config(shape)
        inputs, nets = make_inputs(shape, cfg, key)
        fused_impls = [(f"fused rows={r or 'by width'} warps={w}", "fused", r, w)
                       for r in args.rows for w in args.num_warps]
        impls = [] if args.check_only else [("xla", "xla", None, None), *fused_impls]
        xla_ms = None
        for label, impl, rows, warps in impls:  # rows None: the fused kernels' own choice, by width
            kernels.NUM_WARPS = warps or kernels.NUM_WARPS  # read when the kernels are traced
            try:
                step = update_fn(impl, cfg, nets, shape["runs"], rows, packed=True)
                run_inputs = inputs
                if impl == "fused":  # what a fused run carries between updates: the packed agent
                    state, batch = inputs[0], inputs[1]
                    s = fused.shapes_of(cfg, batch["obs"].shape[-1], batch["action"].shape[-1])
                    run_inputs = (jax.jit(lambda a: fused.pack_agent(a, s))(state), *inputs[1:])  # noqa: B023
                t0 = time.perf_counter()
                compiled = loop_program(step, args.repeats).lower(*run_inputs).compile()
                compile_s = time.perf_counter() - t0
                launches = bench_update.kernel_count(jax.jit(step).lower(*run_inputs).compile().as_text())
                ms = time_program(compiled, run_inputs, args.timings) / args.repeats * 1e3
            except Exception as e:  # noqa: BLE001  a Triton limit in one program must not lose the others
                traceback.print_exc()
                table.append(f"| {name} | {label} | failed: {type(e).__name__}: {str(e).splitlines()[0][:150]} | | | |")
                continue
            xla_ms = ms if impl == "xla" else xla_ms
            ratio = f"{ms / xla_ms:.2f}" if xla_ms else "-"
            table.append(f"| {name} | {label} | {ms:.4f} | {ratio} | {launches} | {compile_s:.1f} |")
            print(table[-1], flush=True)
        if not args.no_check:
            try:
                kernels.NUM_WARPS = args.num_warps[0]
                checks += [f"{name} (runs {shape['runs']}, batch {shape['batch']}, {shape['hidden']}), "
                           f"rows={args.rows[0]}, warps={args.num_warps[0]}:"] + agreement(shape, args.rows[0], key)
            except Exception as e:  # noqa: BLE001
                traceback.print_exc()
                checks.append(f"{name}: the check failed: {type(e).__name__}: {str(e).splitlines()[0][:150]}")
            print("\n".join(checks[-3:]), flush=True)
        report.write(args.out, lines + ["## One update", ""] + table + ["", "## Same update?", ""] + checks)
    print("\n".join(["", "## One update", ""] + table + ["", "## Same update?", ""] + checks), flush=True)


if __name__ == "__main__":
    main()

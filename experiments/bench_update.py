"""What one update costs, and what the training iteration costs around it, by variant, in one process.

Sections:
  update     train.learn alone (sample with IS weights, critic and actor steps, soft targets, new
             priorities, the noise's adaptation), --repeats x U updates in one jitted call on a full
             buffer: ms per update, and the kernels (approx.) one update compiles to
  iteration  one full training iteration at the same shapes (act in every env, store, U updates):
             ms per iteration against (raw env step + U x that variant's update)

A variant is a name and config overrides (VARIANTS), compiled separately, all timed in this process:

  pddpg         the defaults: prioritized replay (cumsum), TF32 matmuls on an H100 (JAX's default)
  ddpg          replay.prioritized=false: uniform replay
  float32       agent.matmul_precision=float32: full float32 matrix products
  bfloat16      agent.matmul_precision=bfloat16
and ablations, which change the algorithm or its shapes, to see where an update's time goes:
  gaussian      noise=gaussian: no parameter-noise adaptation (its measurement every adapt_every updates)
  no_layernorm  agent.layer_norm=false
  nets_64       64x64 actor and critic: what is left when the matrix work nearly goes
  batch_1024, batch_256   smaller batches: time that does not shrink with the batch is per-kernel overhead
and, only when named (--variants pddpg fused): fused, the opt-in Pallas learner
(pddpg_jax.experimental.fused.learner; experiments/bench_fused.py times it alone, at the paper grid's shapes too)
The stages section times parts of the default update alone, U x --repeats times in one jitted loop:
  networks      agent.update (TD target, critic and actor steps, soft targets) on one fixed batch
  replay        the sampler with IS weights and the priority update, without the networks

    python experiments/bench_update.py --out experiments/results/update.md
    python experiments/bench_update.py --quick        # tiny CPU smoke run
"""
from __future__ import annotations

from pddpg_jax import guard  # first: a bad environment (MUJOCO_GL) is one line, not a traceback

import argparse
import concurrent.futures
import re
import time

import jax
import jax.numpy as jnp

import bench_common
import bench_train
import report
from pddpg_jax import agent as agent_lib
from pddpg_jax import train

VARIANTS = {
    "pddpg": {},
    "ddpg": {"replay.prioritized": False},
    "float32": {"agent.matmul_precision": "float32"},
    "bfloat16": {"agent.matmul_precision": "bfloat16"},
    "gaussian": {"noise.kind": "gaussian"},
    "no_layernorm": {"agent.layer_norm": False},
    "nets_64": {"agent.actor_hidden": (64, 64), "agent.critic_hidden": (64, 64)},
    "batch_1024": {"train.batch_size": 1024},
    "batch_256": {"train.batch_size": 256},
    "fused": {},  # the defaults with the fused learner (learner_of)
}
OPT_IN = ("fused",)  # not in the default run: a Triton program that fails to compile would stop it
STAGES = ("networks", "replay")
# What a GPU program launches: one kernel per fusion, library call (cuBLAS) or unfused heavy op.
KERNEL_OPS = ("fusion", "custom-call", "copy", "sort", "scatter", "gather", "reduce", "dot", "convolution",
              "dynamic-update-slice", "dynamic-slice", "concatenate", "select-and-scatter", "reduce-window")


def learner_of(variant: str):
    """The learner maker a variant trains with (train.make_parts' `learner`)."""
    if variant == "fused":
        from pddpg_jax.experimental import fused
        return fused.learner
    return agent_lib.learner


def override(cfg, overrides: dict):
    """cfg with {"section.field": value} replaced (through Config.replace)."""
    sections: dict[str, dict] = {}
    for path, value in overrides.items():
        section, field = path.split(".")
        sections.setdefault(section, {})[field] = value
    return cfg.replace(**sections)


def kernel_count(hlo_text: str) -> int:
    """Kernel-launching instructions of an optimised HLO module outside fused computations (an
    approximation: while and conditional bodies are counted once, as the text lists them)."""
    count, fused = 0, False
    for line in hlo_text.splitlines():
        if line and not line[0].isspace():  # a computation's header (or ENTRY, or the module line)
            name = line.split("(")[0].lstrip("%").removeprefix("ENTRY ").lstrip("%")
            fused = name.startswith(("fused", "wrapped")) or ".fused" in name
        elif not fused and " = " in line:
            # the opcode is the first lower-case word before "(" after the result's shape (tuples included)
            opcode = re.search(r"([a-z][a-z0-9\-]*)\(", line.split(" = ", 1)[1])
            count += bool(opcode and opcode.group(1) in KERNEL_OPS)
    return count


def full_buffer_state(parts, key):
    """A training state whose buffer is full of random transitions (priority 1: new items' max)."""
    cfg = parts.cfg
    state = train.init(parts, key)
    n, k1, k2, k3 = cfg.replay.capacity, *jax.random.split(key, 3)
    obs = jax.random.normal(k1, (n, parts.obs_size))
    items = {"obs": obs, "action": jax.random.uniform(k2, (n, parts.action_size), minval=-1, maxval=1),
             "reward": jax.random.normal(k3, (n,)), "next_obs": obs + 0.01, "terminated": jnp.zeros(n)}
    buffer = train.make_buffer(cfg, state.hparams)
    return state.replace(replay=buffer.add(state.replay, items))


def update_job(label, cfg, repeats: int, learner=agent_lib.learner) -> bench_common.Job:
    parts = train.make_parts(cfg, learner=learner)

    def run(state):
        return jax.lax.fori_loop(0, repeats, lambda i, s: train.learn(parts, s, jax.random.fold_in(s.key, i))[0], state)
    return bench_common.Job(label, jax.jit(run, donate_argnums=0),
                           jax.jit(lambda key: full_buffer_state(parts, key)), (jax.random.PRNGKey(0),))


def stage_job(label, cfg, repeats: int, stage: str) -> bench_common.Job:
    """One part of the update alone, U x repeats times in a fori_loop, on a full buffer."""
    parts = train.make_parts(cfg)
    n, size = repeats * cfg.train.updates_per_iteration, cfg.train.batch_size

    def networks(state):
        buf = train.make_buffer(cfg, state.hparams)
        batch, _, weights = buf.sample(state.replay, state.key, size, 1.0)
        inputs = {**batch, "obs": parts.policy.normalize(state.normalizer, batch["obs"]),
                  "next_obs": parts.policy.normalize(state.normalizer, batch["next_obs"])}
        step = lambda i, agent: agent_lib.update(agent, inputs, weights, cfg, state.hparams, parts.nets)[0]  # noqa: E731
        return state.replace(agent=jax.lax.fori_loop(0, n, step, state.agent))

    def replay_only(state):
        buf = train.make_buffer(cfg, state.hparams)

        def step(i, replay):  # new priorities from the batch itself, so that each step needs the last
            batch, indices, _ = buf.sample(replay, jax.random.fold_in(state.key, i), size, 0.7)
            return buf.update(replay, indices, jnp.abs(batch["reward"]))
        return state.replace(replay=jax.lax.fori_loop(0, n, step, state.replay))

    run = {"networks": networks, "replay": replay_only}[stage]
    return bench_common.Job(label, jax.jit(run, donate_argnums=0),
                           jax.jit(lambda key: full_buffer_state(parts, key)), (jax.random.PRNGKey(0),))


def one_update_kernels(configs: dict, workers: int) -> dict:
    """{variant: kernels of one update (U = 1, no loop around it)}, compiled concurrently."""
    lowered = {}
    for v, cfg in configs.items():
        parts = train.make_parts(override(cfg, {"train.updates_per_iteration": 1}), learner=learner_of(v))
        state = jax.eval_shape(lambda key: full_buffer_state(parts, key), jax.random.PRNGKey(0))
        lowered[v] = jax.jit(lambda s, parts=parts: train.learn(parts, s, s.key)[0]).lower(state)
    with concurrent.futures.ThreadPoolExecutor(max_workers=workers) as pool:
        texts = pool.map(lambda low: low.compile().as_text(), lowered.values())
        return {v: kernel_count(text) for v, text in zip(lowered, texts)}


# The update's shapes, as the command line gives them, and --quick's tiny ones (a CPU smoke test).
QUICK_SHAPES = {"env": "fast", "num_envs": 8, "updates": 2, "batch": 32, "capacity": 1024, "repeats": 2}


def add_shape_arguments(p: argparse.ArgumentParser):
    """--env, --num-envs, --updates, --batch, --capacity, --repeats and --quick (profile_update has them too)."""
    p.add_argument("--env", default="ant")
    p.add_argument("--num-envs", type=int, default=1024)
    p.add_argument("--updates", type=int, default=8, help="U, updates per iteration (per learn call)")
    p.add_argument("--batch", type=int, default=4096)
    p.add_argument("--capacity", type=int, default=2**20)
    p.add_argument("--repeats", type=int, default=25, help="learn calls (U updates each) per timed call")
    p.add_argument("--quick", action="store_true", help="tiny sizes on the `fast` env (CPU smoke test)")


def main():
    p = guard.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_shape_arguments(p)
    p.add_argument("--variants", nargs="+", default=[v for v in VARIANTS if v not in OPT_IN], choices=list(VARIANTS))
    p.add_argument("--section", nargs="+", default=["update", "stages", "iteration"],
                   choices=["update", "stages", "iteration"])
    p.add_argument("--iteration-variants", nargs="+", default=["pddpg", "ddpg"],
                   choices=list(VARIANTS), help="the variants of the iteration section (each an MJX compile)")
    p.add_argument("--steps", type=int, default=20, help="iterations per timed call (iteration section)")
    p.add_argument("--timings", type=int, default=3, help="timed calls per program (the median is reported)")
    p.add_argument("--workers", type=int, default=8, help="concurrent compilations")
    p.add_argument("--out", default=None)
    args = p.parse_args()
    if args.quick:
        vars(args).update(QUICK_SHAPES, steps=2, timings=1)

    lines = report.header("bench_update", f"{args.env}, {args.num_envs} envs, U = {args.updates}, batch "
                          f"{args.batch}, buffer {args.capacity:,} (full), adaptive parameter noise")
    print("\n".join(lines), flush=True)
    base = bench_train.make_config(args.env, args.num_envs, args.updates, args.steps, args.batch, args.capacity)
    configs = {v: override(base, VARIANTS[v]) for v in args.variants}
    jobs = {}
    if "update" in args.section:
        jobs |= {("update", v): update_job(("update", v), cfg, args.repeats, learner_of(v)) for v, cfg in configs.items()}
    if "stages" in args.section:
        jobs |= {("stage", st): stage_job(("stage", st), base, args.repeats, st) for st in STAGES}
    if "iteration" in args.section:
        env_job = bench_train.raw_env_job(args.env, args.num_envs, args.steps)
        jobs[env_job.label] = env_job
        jobs |= {("iteration", v): bench_train.chunk_job(("iteration", v), override(base, VARIANTS[v]), learner=learner_of(v))
                 for v in args.iteration_variants}

    seconds = {}
    labels = list(jobs)
    for start in range(0, len(labels), args.workers):
        batch = [jobs[label] for label in labels[start:start + args.workers]]
        bench_common.compile_all(batch, args.workers)
        for job in batch:
            seconds[job.label] = bench_common.seconds_per_call(job, args.timings)
            print(f"timed {job.label}: {seconds[job.label] * 1e3:.2f} ms per call", flush=True)
            job.compiled = job.compiled_init = job.lowered = job.lowered_init = None

    per_update = {v: seconds[("update", v)] / (args.repeats * args.updates) for v in args.variants
                  if ("update", v) in seconds}
    stage_ms = {st: seconds[("stage", st)] / (args.repeats * args.updates) for st in STAGES if ("stage", st) in seconds}
    env_ms = seconds[env_job.label] / args.steps * 1e3 if "iteration" in args.section else None

    def report_lines(kernels: dict) -> list[str]:
        out = []
        if per_update:
            first = args.variants[0]
            out += ["## One update", "",
                    f"| variant | overrides | ms per update | vs {first} | kernels per update (approx.) | compile s |",
                    "|---|---|---|---|---|---|"]
            for v, ms in per_update.items():
                overrides = (" ".join(f"{k}={str(x).lower()}" for k, x in VARIANTS[v].items())
                             or ("the fused learner" if v == "fused" else "(defaults)"))
                out.append(f"| {v} | {overrides} | {ms * 1e3:.3f} | {ms / per_update[first]:.2f} | "
                           f"{kernels.get(v, 'not counted')} | {jobs[('update', v)].compile_s:.1f} |")
            if "pddpg" in per_update and "ddpg" in per_update:
                out.append(f"\nPDDPG / DDPG per update: {per_update['pddpg'] / per_update['ddpg']:.2f}")
            out.append("")
        if stage_ms:
            total = per_update.get("pddpg")  # the defaults' full update, when it was timed
            out += ["## Parts of the default update, each alone", "",
                    "| part | ms per update | share of the full update |", "|---|---|---|"]
            out += [f"| {st} | {ms * 1e3:.3f} | " + (f"{ms / total:.2f} |" if total else "- |")
                    for st, ms in stage_ms.items()]
            out.append("")
        if env_ms is not None:
            out += ["## One training iteration", "",
                    f"Raw env step ({args.env}, {args.num_envs} envs, random actions): {env_ms:.2f} ms.", "",
                    "| variant | ms per iteration | env steps/s | env step + U x update, ms | iteration / that | compile s |",
                    "|---|---|---|---|---|---|"]
            for v in args.iteration_variants:
                ms = seconds[("iteration", v)] / args.steps * 1e3
                parts = env_ms + args.updates * per_update[v] * 1e3 if v in per_update else float("nan")
                out.append(f"| {v} | {ms:.2f} | {args.num_envs / ms * 1e3:,.0f} | {parts:.2f} | {ms / parts:.2f} | "
                           f"{jobs[('iteration', v)].compile_s:.1f} |")
            out.append("")
        return out

    # The timings first (written and printed), then the kernel counts, which compile every update again.
    print("\n".join(report_lines({})), flush=True)
    report.write(args.out, lines + report_lines({}))
    if per_update:
        t0 = time.perf_counter()
        kernels = one_update_kernels({v: configs[v] for v in per_update}, args.workers)
        print(f"counted the kernels of one update in {time.perf_counter() - t0:.1f} s: {kernels}", flush=True)
        lines += report_lines(kernels)
        report.write(args.out, lines)


if __name__ == "__main__":
    main()

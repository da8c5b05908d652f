"""What the fused update's kernels cost a GPU, measured on a CPU: registers, spills, shared memory, and the
XLA ops around them (issue 31).

    pip install -e '.[fused-check]'      # the triton wheel: its compiler and ptxas, ~1 GB installed
    python experiments/fused_resources.py [--shapes paper mjx_default] [--out experiments/results/fused_resources.md]
    python experiments/fused_resources.py --shapes mjx_default --kernels critic_td_grads   # one kernel: one experiment

No GPU is needed. For each shape, one fused update is lowered for `cuda` on the CPU; the Triton module
that Pallas' lowering builds for each kernel is kept and compiled by the `triton` package for
GPUTarget("cuda", 90, 32) with the kernel's num_warps, and its ptxas (`-v`, the same wheel) reports
registers, stack, spill stores and loads per thread; Triton reports the shared memory. Then the same
update is compiled for the CPU with every kernel an opaque call (a pure_callback of the kernel's
shapes) and the ops of the optimized program are counted: what would run around the kernels.

Goals (issue 31): no spill at 64 wide, under 1 KB per thread at 256 wide, under 20 ops around the
kernels, shared memory within a Hopper SM's 227 KB.
"""
from __future__ import annotations

import os

from pddpg_jax import guard  # noqa: E402  first of pddpg_jax: a bad environment (MUJOCO_GL) is one line

import collections
import concurrent.futures
import contextlib
import datetime
import io
import math
import re
import tempfile
import time

from pddpg_jax import provenance

OBS, ACT = 17, 6  # halfcheetah's, as tests/test_fused.py
# name: (AgentConfig fields, batch size): the paper grid's learner and the MJX default.
SHAPES = {
    "paper": (dict(actor_hidden=(64, 64), critic_hidden=(64, 64), critic_action_layer=1, actor_after_critic=False,
                   critic_l2=0.01), 64),
    "mjx_default": (dict(actor_hidden=(256, 256), critic_hidden=(256, 256)), 4096),
}
SHARED_MEMORY_LIMIT = 227 * 1024  # bytes a Hopper block may use
SPILL_GOALS = {"paper": 0, "mjx_default": 1024}  # bytes per thread
OP_GOAL = 20
KERNELS = ("critic_td_grads", "critic_adam_soft_update", "actor_dpg_grads", "actor_adam_soft_update")  # fused's names
# Ops that are no work of their own: the program's plumbing.
FREE_OPS = {"parameter", "constant", "tuple", "get-tuple-element", "bitcast"}


def update_inputs(shape: str):
    """(cfg, hp, nets, agent state, batch, weights) of a fused update at `shape`."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    import pddpg_jax as pj
    from pddpg_jax import agent
    from pddpg_jax.networks import make_networks

    fields, batch_size = SHAPES[shape]
    cfg = pj.Config(env="fast", agent=pj.AgentConfig(**fields))
    hp = pj.hyperparams(cfg)
    nets = make_networks(cfg, ACT)
    state = agent.init(jax.random.PRNGKey(0), cfg, hp, nets, OBS, ACT)
    rng = np.random.default_rng(0)
    batch = {"obs": jnp.asarray(rng.normal(size=(batch_size, OBS)), jnp.float32),
             "action": jnp.asarray(rng.uniform(-1, 1, size=(batch_size, ACT)), jnp.float32),
             "reward": jnp.zeros(batch_size), "next_obs": jnp.zeros((batch_size, OBS)),
             "terminated": jnp.zeros(batch_size)}
    return cfg, hp, nets, state, batch, jnp.ones(batch_size)


def one_update(shape: str):
    """(the fused update as a function of its arrays, those arrays): what a training step runs, on the
    state the fused learner keeps (fused.PackedAgent)."""
    from pddpg_jax.experimental import fused

    cfg, hp, nets, state, batch, weights = update_inputs(shape)
    learner = fused.learner(cfg, nets, OBS, ACT)
    return learner.update, (learner.from_agent_state(state), batch, weights, hp)


def triton_modules(shape: str) -> list[dict]:
    """Each kernel of one update lowered for cuda: {name, grid, num_warps, num_stages, ttir}."""
    import jax
    from jax._src.pallas.triton import pallas_call_registration as registration

    from pddpg_jax.experimental.fused import kernels

    built = []
    lower_module = registration.lowering.lower_jaxpr_to_triton_module

    def keep(jaxpr, grid_mapping, *args, **kwargs):
        result = lower_module(jaxpr, grid_mapping, *args, **kwargs)
        built.append({"name": jaxpr.debug_info.func_name, "grid": tuple(result.grid),
                      "ttir": result.module.operation.get_asm()})
        return result

    registration.lowering.lower_jaxpr_to_triton_module = keep
    interpret, kernels._interpret = kernels._interpret, lambda: False
    try:
        step, args = one_update(shape)
        lowered = jax.jit(step).trace(*args).lower(lowering_platforms=("cuda",))
    finally:
        registration.lowering.lower_jaxpr_to_triton_module = lower_module
        kernels._interpret = interpret
    # num_warps and num_stages as the custom calls carry them, in the order the kernels were lowered.
    text = re.sub(r'ir = "(?:[^"\\]|\\.)*"', "ir = ...", lowered.as_text())  # the modules' bytecode
    calls = re.findall(r"@__gpu\$xla\.gpu\.triton\(.*?mhlo\.backend_config = \{(.*?)\}", text)
    assert len(calls) == len(built), (len(calls), len(built))
    for index, (kernel, config) in enumerate(zip(built, calls)):
        kernel["index"] = index  # the order the update runs them
        kernel["num_warps"] = int(re.search(r"num_warps = (\d+)", config).group(1))
        kernel["num_stages"] = int(re.search(r"num_stages = (\d+)", config).group(1))
        assert re.search(rf'name = "{re.escape(kernel["name"])}"', config), (kernel["name"], config[:200])
    return built


PTXAS_FIELDS = {
    "registers": r"Used (\d+) registers",
    "stack": r"(\d+) bytes stack frame",
    "spill_stores": r"(\d+) bytes spill stores",
    "spill_loads": r"(\d+) bytes spill loads",
}


def compile_for_sm90(kernel: dict) -> dict:
    """Triton's compilation of one kernel for sm_90a; ptxas' and Triton's resource report."""
    os.environ.setdefault("TRITON_DEFAULT_FP_FUSION", "1")  # Triton 3.9's default, said out loud
    import triton
    from triton.backends.compiler import GPUTarget

    triton.knobs.nvidia.dump_ptxas_log = True  # Triton runs ptxas -v; keep what it says
    triton.knobs.compilation.always_compile = True  # a cached kernel would skip ptxas, and its report
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, f"{kernel['name']}.ttir")
        with open(path, "w") as f:
            f.write(kernel["ttir"])
        log = io.StringIO()
        start = time.perf_counter()
        with contextlib.redirect_stdout(log):
            compiled = triton.compile(path, target=GPUTarget("cuda", 90, 32),
                                      options={"num_warps": kernel["num_warps"], "num_stages": kernel["num_stages"]})
        seconds = time.perf_counter() - start
    text = log.getvalue()
    report = {field: int(m.group(1)) if (m := re.search(pattern, text)) else None
              for field, pattern in PTXAS_FIELDS.items()}
    return {**{k: v for k, v in kernel.items() if k != "ttir"}, **report, "shared": compiled.metadata.shared,
            "seconds": seconds}


def opaque_op_counts(shape: str) -> collections.Counter:
    """The ops of one update compiled for the CPU with each kernel a pure_callback (an opaque call):
    {op (a fusion by its kind: what it computes, roughly): count}, the kernels under 'kernel'."""
    import jax
    import numpy as np

    from pddpg_jax.experimental.fused import kernels

    def opaque(kernel, out_shape, **kwargs):
        def call(*args):
            return jax.pure_callback(lambda *a: [np.zeros(o.shape, o.dtype) for o in out_shape], list(out_shape), *args)
        return call

    pallas_call = kernels._pallas_call
    kernels._pallas_call = opaque
    try:
        step, args = one_update(shape)
        hlo = jax.jit(step).lower(*args).compile().as_text()
    finally:
        kernels._pallas_call = pallas_call
    entry = hlo[hlo.index("\nENTRY "):]
    entry = entry[:entry.index("\n}\n")]
    counts = collections.Counter()
    for line in entry.splitlines()[1:]:
        op = opcode(line)
        if op is None:
            continue
        if op in FREE_OPS:
            continue
        if op == "custom-call" and "callback" in line:
            op = "kernel"
        elif op == "fusion":
            called = re.search(r"calls=%?([\w.\-]+)", line).group(1)
            op = f"fusion ({fused_root(hlo, called)})"
        counts[op] += 1
    return counts


def opcode(line: str) -> str | None:
    """The opcode of an HLO instruction's line `%name = shape opcode(operands), ...` (shape maybe a tuple)."""
    m = re.match(r"\s*(?:ROOT )?%?[\w.\-]+ = ", line)
    if not m:
        return None
    rest, depth = line[m.end():], 0
    for i, c in enumerate(rest):  # skip the shape: up to the first space outside parentheses
        depth += {"(": 1, ")": -1}.get(c, 0)
        if c == " " and depth == 0:
            break
    op = re.match(r"\s*([\w\-]+)\(", rest[i:])
    return op.group(1) if op else None


def fused_root(hlo: str, computation: str) -> str:
    """The op at the root of a fused computation (slice, pad, concatenate, ...)."""
    m = re.search(rf"\n%?{re.escape(computation)} [^\n]*\{{\n(.*?)\n\}}", hlo, flags=re.S)
    root = re.search(r"ROOT %?[\w.\-]+ = \S+ ([\w\-]+)\(", m.group(1)) if m else None
    return root.group(1) if root else "?"


def spill(row: dict) -> int:
    return max(row["spill_stores"] or 0, row["spill_loads"] or 0)


def report(rows: dict, ops: dict, seconds: float, commit: str) -> str:
    import jax
    import triton
    lines = [
        "# The fused update's kernels on sm_90a: registers, spills, shared memory, ops around them",
        "",
        f"CPU compile for sm_90a, no GPU. {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC, "
        f"commit {commit}, jax {jax.__version__}, triton {triton.__version__} (its ptxas), "
        f"{seconds:.0f} s on this machine's CPU:",
        "",
        "    python experiments/fused_resources.py",
        "",
        "Halfcheetah's sizes (obs 17, action 6). paper: 64-64 LayerNorm, batch 64, the action at layer 1. "
        "mjx_default: 256-256 LayerNorm, batch 4,096. Registers and spills are ptxas' (per thread; a spill is the "
        "larger of its stores and loads), shared memory Triton's (per program). ops: the optimized CPU program of "
        "one update with the kernels as opaque calls, parameters, constants, tuples and bitcasts not counted.",
        "",
        "| shape | kernel | programs | warps | registers | stack B | spill stores B | spill loads B | shared KB |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for shape, kernels in rows.items():
        for r in kernels:
            lines.append(f"| {shape} | `{r['name']}` | {math.prod(r['grid'])} | {r['num_warps']} | "
                         f"{r['registers']} | {r['stack']} | {r['spill_stores']} | {r['spill_loads']} | "
                         f"{r['shared'] / 1024:.1f} |")
    lines += ["", "| shape | ops around the kernels | kernels | by op |", "|---|---|---|---|"]
    for shape, counts in ops.items():
        around = sum(n for op, n in counts.items() if op != "kernel")
        by_op = ", ".join(f"{op} {n}" for op, n in counts.most_common() if op != "kernel")
        lines.append(f"| {shape} | {around} | {counts['kernel']} | {by_op} |")
    lines += ["", "## Goals", ""]
    for shape, kernels in rows.items():
        worst = max(spill(r) for r in kernels)
        goal = SPILL_GOALS.get(shape)
        if goal is not None:
            met = worst <= goal if goal == 0 else worst < goal
            lines.append(f"- {shape}: largest spill {worst} B per thread; goal "
                         f"{'none' if goal == 0 else f'under {goal} B'}: {'met' if met else 'MISSED'}.")
        most = max(r["shared"] for r in kernels)
        lines.append(f"- {shape}: most shared memory {most / 1024:.1f} KB; limit {SHARED_MEMORY_LIMIT // 1024} KB: "
                     f"{'met' if most <= SHARED_MEMORY_LIMIT else 'MISSED'}.")
    for shape, counts in ops.items():
        around = sum(n for op, n in counts.items() if op != "kernel")
        lines.append(f"- {shape}: {around} ops around the kernels; goal under {OP_GOAL}: "
                     f"{'met' if around < OP_GOAL else 'MISSED'}.")
    return "\n".join(lines) + "\n"


def main(argv=None):
    parser = guard.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--shapes", nargs="+", default=list(SHAPES), choices=list(SHAPES))
    parser.add_argument("--kernels", nargs="+", default=None, choices=KERNELS,
                        help="compile only these kernels (a 256-wide gradient kernel takes minutes)")
    parser.add_argument("--jobs", type=int, default=2, help="kernels compiled at once (processes)")
    parser.add_argument("--out", default=None, help="write the report here (markdown) as well as to stdout")
    args = parser.parse_args(argv)
    start, commit = time.perf_counter(), provenance.commit()  # the code measured: what is checked out now
    ops = {shape: opaque_op_counts(shape) for shape in args.shapes}
    for shape, counts in ops.items():
        print(shape, "ops:", dict(counts), flush=True)
    kernels = {shape: [k for k in triton_modules(shape) if args.kernels is None or k["name"] in args.kernels]
               for shape in args.shapes}
    rows = {shape: [] for shape in args.shapes}
    with concurrent.futures.ProcessPoolExecutor(args.jobs) as pool:
        futures = {pool.submit(compile_for_sm90, k): shape for shape, ks in kernels.items() for k in ks}
        for future in concurrent.futures.as_completed(futures):
            row = future.result()
            print(futures[future], row, flush=True)
            rows[futures[future]].append(row)
    for shape in rows:
        rows[shape].sort(key=lambda r: r["index"])
    text = report(rows, ops, time.perf_counter() - start, commit)
    print(text)
    if args.out:
        with open(args.out, "w") as f:
            f.write(text)


if __name__ == "__main__":
    main()

"""Where one update's time goes on the device: a jax.profiler trace of bench_update's update program
(--repeats x U updates in one jitted loop on a full buffer), its kernels summed by the named scope they
were traced in (train.learn and agent.update name theirs: SCOPES), beside the update's wall-clock.

Kernel time per update well below the wall-clock per update means the device waits between kernels
(launch overhead, host work); kernel time close to it means the kernels themselves are the cost. On a
CPU the traced events are XLA's thunks, and they nest (a loop's time holds its body's): rough shares only.

    python experiments/profile_update.py --out experiments/results/profile.md
    python experiments/profile_update.py --variants pddpg batch_256 --out profile.md
    python experiments/profile_update.py --command-buffers off --out profile_nocb.md   # kernels by scope on a GPU
    python experiments/profile_update.py --quick        # tiny CPU smoke run

On a GPU, XLA runs most of the update inside command buffers (CUDA graphs), whose kernels all name the
buffer rather than their HLO op: the default run gives the update's real wall-clock and its kernels by
name, `--command-buffers off` their scopes.
"""
from __future__ import annotations

from pddpg_jax import guard  # first: a bad environment (MUJOCO_GL) is one line, not a traceback

import argparse
import collections
import glob
import os
import re
import tempfile

import jax

import bench_common
import bench_train
import bench_update
import report

# The named scopes of one update, in the order it runs them (pddpg_jax/train.py, pddpg_jax/agent.py).
SCOPES = ("replay_sample", "td_target", "critic_step", "actor_step", "soft_targets", "noise_adapt", "replay_update")
# XLA's command buffers (CUDA graphs) hold many kernels, each of which names the buffer as its hlo_op.
IN_COMMAND_BUFFER = "(in a command buffer)"
# Timeline lines the profiler derives from the kernels themselves: counting them would count twice.
DERIVED_LINES = ("XLA Modules", "XLA Ops", "XLA TraceMe", "Framework Name Scope", "Framework Ops", "Steps",
                 "Source code")


def op_scopes(hlo_text: str, names: tuple[str, ...] = SCOPES) -> dict[str, str]:
    """{HLO instruction name: the innermost of `names` in its op_name metadata, else 'other'}; a scope traced
    under vmap reads "vmap(critic_step)" there. (A program from a persistent compilation cache keeps the
    metadata it was compiled with, even if a scope was renamed since.)"""
    scopes = {}
    for line in hlo_text.splitlines():
        m = re.match(r"\s*(?:ROOT )?%?([\w.\-]+) = .*?op_name=\"([^\"]*)\"", line)
        if m:
            parts = [re.sub(r"^(?:vmap\()+|\)+$", "", p) for p in m.group(2).split("/")]
            scopes[m.group(1)] = next((p for p in reversed(parts) if p in names), "other")
    return scopes


def kernel_events(profile, module_name: str) -> tuple[str, list[tuple[str, str, float]]]:
    """(where they came from, [(hlo_op, event name, duration in ns)]) of the kernels of HLO module
    `module_name`. On a GPU these are the device planes' stream events; without a device plane (the CPU,
    or a GPU whose trace lacks one), the host events that name an hlo_op."""
    planes = [p for p in profile.planes if p.name.startswith("/device:")]
    source = ("device planes: " + ", ".join(p.name for p in planes) if planes
              else "host events (the trace has no device plane)")
    out = []
    for plane in planes or profile.planes:
        for line in plane.lines:
            if line.name in DERIVED_LINES:
                continue
            for e in line.events:
                stats = dict(e.stats)
                module = str(stats.get("hlo_module", ""))
                if (stats.get("hlo_op") or planes) and (not module or module.startswith(module_name)):
                    out.append((str(stats.get("hlo_op", "")), e.name, e.duration_ns))
    return source, out


def summarise(events, scopes: dict[str, str], updates: int):
    """({scope: (kernels, us) per update}, [(kernel, scope, count, us) per update, largest first]). A
    kernel that ran inside a command buffer names the buffer as its hlo_op: it is listed by its own name,
    under IN_COMMAND_BUFFER."""
    by_scope = collections.defaultdict(lambda: [0, 0.0])
    by_kernel = collections.defaultdict(lambda: [0, 0.0])
    for op, name, ns in events:
        if op.startswith("command_buffer"):
            scope, kernel = IN_COMMAND_BUFFER, f"{name} [{op}]"
        else:
            scope, kernel = scopes.get(op, "other" if op else "(no HLO op: copies, library calls)"), op or name
        for table, key in ((by_scope, scope), (by_kernel, (kernel, scope))):
            table[key][0] += 1
            table[key][1] += ns / 1e3
    per = lambda t: {k: (n / updates, us / updates) for k, (n, us) in t.items()}  # noqa: E731
    kernels = sorted(((k, s, n, us) for (k, s), (n, us) in per(by_kernel).items()), key=lambda r: -r[3])
    return per(by_scope), kernels


def profile_variant(variant: str, cfg, repeats: int, calls: int) -> dict:
    """Time bench_update's update program (median of `calls`), then trace `calls` more calls of it."""
    job = bench_update.update_job(variant, cfg, repeats)
    bench_common.compile_all([job], 1)
    hlo = job.compiled.as_text()
    module_name = re.match(r"HloModule ([\w.\-]+)", hlo).group(1)
    updates = repeats * cfg.train.updates_per_iteration
    wall_us = bench_common.seconds_per_call(job, calls) / updates * 1e6
    state = jax.block_until_ready(job.compiled(job.compiled_init(*job.init_args)))
    with tempfile.TemporaryDirectory() as trace_dir:
        jax.profiler.start_trace(trace_dir)
        for _ in range(calls):
            state = jax.block_until_ready(job.compiled(state))
        jax.profiler.stop_trace()
        profile = jax.profiler.ProfileData.from_file(glob.glob(f"{trace_dir}/**/*.xplane.pb", recursive=True)[0])
        source, events = kernel_events(profile, module_name)
    by_scope, kernels = summarise(events, op_scopes(hlo), calls * updates)
    return {"wall_us": wall_us, "by_scope": by_scope, "kernels": kernels, "source": source}


def report_lines(variant: str, result: dict, top: int) -> list[str]:
    wall, by_scope = result["wall_us"], result["by_scope"]
    kernel_us = sum(us for _, us in by_scope.values())
    kernels = sum(n for n, _ in by_scope.values())
    lines = [f"## {variant}", "",
             f"Wall-clock {wall:.1f} us per update; its kernels take {kernel_us:.1f} us ({kernel_us / wall:.0%} "
             f"of it), {kernels:.0f} kernels per update (mean {kernel_us / max(kernels, 1):.1f} us each). "
             f"Traced: {result['source']}.", "",
             "| scope | kernels per update | us per update | share of kernel time |", "|---|---|---|---|"]
    order = [s for s in (*SCOPES, "other") if s in by_scope] + [s for s in by_scope if s not in (*SCOPES, "other")]
    lines += [f"| {s} | {by_scope[s][0]:.1f} | {by_scope[s][1]:.1f} | {by_scope[s][1] / kernel_us:.0%} |"
              for s in order]
    if IN_COMMAND_BUFFER in by_scope:
        lines += ["", f"{by_scope[IN_COMMAND_BUFFER][1] / kernel_us:.0%} of the kernel time ran inside XLA's command "
                  "buffers (CUDA graphs), whose kernels name the buffer instead of their HLO op: "
                  "`--command-buffers off` attributes them to the scopes, at the cost of one launch per kernel."]
    lines += ["", f"The {top} largest kernels:", "", "| kernel (HLO op) | scope | per update | us per update |",
              "|---|---|---|---|"]
    lines += [f"| {k[:60]} | {s} | {n:.2f} | {us:.2f} |" for k, s, n, us in result["kernels"][:top]]
    return lines + [""]


def main(argv=None):
    p = guard.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    bench_update.add_shape_arguments(p)
    p.add_argument("--variants", nargs="+", default=["pddpg"], choices=list(bench_update.VARIANTS))
    p.add_argument("--calls", type=int, default=3, help="calls timed, then as many traced")
    p.add_argument("--top", type=int, default=15, help="kernels listed")
    p.add_argument("--command-buffers", choices=("on", "off"), default="on",
                   help="off: XLA launches every kernel itself (no CUDA graphs), so each names its HLO op")
    p.add_argument("--out", default=None)
    args = p.parse_args(argv)
    if args.quick:
        vars(args).update(bench_update.QUICK_SHAPES, calls=1)
    if args.command_buffers == "off":  # XLA reads its flags when the backend starts: at the first device use
        os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} --xla_gpu_enable_command_buffer=".strip()

    lines = report.header("profile_update", f"{args.env}, {args.num_envs} envs, U = {args.updates}, batch "
                          f"{args.batch}, buffer {args.capacity:,} (full), {args.repeats} x U updates per call, "
                          f"command buffers {args.command_buffers}")
    base = bench_train.make_config(args.env, args.num_envs, args.updates, 1, args.batch, args.capacity)
    results = {}
    for v in args.variants:
        results[v] = profile_variant(v, bench_update.override(base, bench_update.VARIANTS[v]), args.repeats,
                                     args.calls)
        section = report_lines(v, results[v], args.top)
        print("\n".join(section), flush=True)
        lines += section
        report.write(args.out, lines)
    return results


if __name__ == "__main__":
    main()

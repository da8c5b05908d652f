"""Why does an MJX step cost what it costs? Raw stepping rate (and with --train, a PDDPG training
iteration with U=4) under variants: XLA flags, or the constraint solver's settings; plus a count of
what one compiled vectorised step launches (kernels, while loops, host round trips).

    python experiments/bench_env_step.py --env ant --num-envs 1024 4096 --train --out experiments/results/env_step.md
    python experiments/bench_env_step.py --env halfcheetah --variants default solver_1_4 solver_1_8

Each variant runs in its own subprocess (XLA reads XLA_FLAGS once, at start-up).
"""
from __future__ import annotations

from pddpg_jax import guard  # first: a bad environment (MUJOCO_GL) is one line, not a traceback

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile

# name: (XLA_FLAGS, extra bench_train.py arguments)
VARIANTS = {
    "default": ("", ()),
    "triton_gemm_any": ("--xla_gpu_triton_gemm_any=true", ()),
    "no_command_buffer": ("--xla_gpu_enable_command_buffer=", ()),
    "command_buffer_while": ("--xla_gpu_enable_command_buffer=FUSION,CUBLAS,CUBLASLT,CUSTOM_CALL,CUDNN,WHILE,CONDITIONAL", ()),
    # Brax's mjx settings for ant and humanoid (Newton, 1 iteration, 4 line-search steps), and a middle way.
    "solver_1_4": ("", ("--solver", "1", "4")),
    "solver_1_8": ("", ("--solver", "1", "8")),
    "solver_4_4": ("", ("--solver", "4", "4")),  # the iterations kept, the line search cut to 4
}
XLA_VARIANTS = [name for name, (_, extra) in VARIANTS.items() if not extra]


def measure(flags: str, extra: tuple, args) -> list[dict]:
    """bench_train's env (and train) records for one variant, in a process of its own (XLA reads
    XLA_FLAGS once, at start-up); a failed run raises with the end of its output."""
    here = os.path.dirname(os.path.abspath(__file__))
    env = dict(os.environ, XLA_FLAGS=(os.environ.get("XLA_FLAGS", "") + " " + flags).strip())
    with tempfile.TemporaryDirectory() as tmp:
        records = os.path.join(tmp, "records.json")
        cmd = [sys.executable, os.path.join(here, "bench_train.py"), "--envs", args.env, "--sizes",
               *map(str, args.num_envs), "--steps", str(args.steps), *extra, "--section", "env",
               *(["train", "--updates", "4"] if args.train else []), "--json", records]
        proc = subprocess.run(cmd, env=env, capture_output=True, text=True)
        if proc.returncode != 0:
            raise RuntimeError(f"bench_train failed (exit {proc.returncode}) for XLA_FLAGS={flags!r} {extra}:\n"
                               + "\n".join((proc.stderr or proc.stdout).strip().splitlines()[-20:]))
        with open(records) as f:
            return json.load(f)


def hlo_stats(env_name: str, num_envs: int) -> str:
    """Counts the ops of one compiled vectorised step: each fusion/custom call is about one kernel."""
    import jax
    import jax.numpy as jnp
    from pddpg_jax import envs

    base = envs.make_env(env_name)
    env = envs.vectorize(base, num_envs, 1000)
    state = jax.jit(env.reset)(jax.random.PRNGKey(0))
    step = jax.jit(env.step).lower(state, jnp.zeros((num_envs, base.action_size))).compile()
    text = step.as_text()
    counts = {k: len(re.findall(pattern, text)) for k, pattern in {
        "fusion kernels": r"= [^\n]*? fusion\(", "while loops": r"= [^\n]*? while\(",
        "custom calls": r"custom-call\(", "gathers (unfused)": r"= [^\n]*? gather\(",
        "scatters (unfused)": r"= [^\n]*? scatter\(", "conditionals": r"= [^\n]*? conditional\("}.items()}
    sys_opt = getattr(getattr(base, "sys", None), "opt", None)
    solver = ""
    if sys_opt is not None:
        solver = f"solver iterations={getattr(sys_opt, 'iterations', '?')}, ls_iterations={getattr(sys_opt, 'ls_iterations', '?')}, "
    n_frames = getattr(base, "_n_frames", "?")
    lines = [f"{env_name}: n_frames={n_frames} physics steps per env step, {solver}dt={getattr(base, 'dt', '?')}"]
    lines += [f"- {k}: {v}" for k, v in counts.items()]
    return "\n".join(lines)


def main():
    p = guard.ArgumentParser(description=__doc__)
    p.add_argument("--env", default="ant")
    p.add_argument("--num-envs", nargs="+", type=int, default=[1024, 4096])
    p.add_argument("--steps", type=int, default=50)
    p.add_argument("--variants", nargs="+", default=XLA_VARIANTS, choices=list(VARIANTS))
    p.add_argument("--train", action="store_true", help="also time a training iteration (U=4) per variant")
    p.add_argument("--out", default=None)
    p.add_argument("--hlo-only", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.hlo_only:
        print(hlo_stats(args.env, args.num_envs[0]))
        return

    rows = ["| variant | XLA_FLAGS or bench_train arguments | num_envs | env steps/s | ms per vectorised step |"
            + (" training env steps/s (U=4) | ms per training iteration |" if args.train else ""),
            "|---|---|---|---|---|" + ("---|---|" if args.train else "")]
    for name in args.variants:
        flags, extra = VARIANTS[name]
        records = measure(flags, extra, args)
        train = {r["num_envs"]: r for r in records if r["section"] == "train"}
        shown = f"`{flags or ' '.join(extra) or '(none)'}`"
        for r in (r for r in records if r["section"] == "env"):
            cells = ""
            if args.train:
                t = train[r["num_envs"]]
                cells = f" {t['env_steps_per_s']:,.0f} | {t['ms_per_iteration']:.2f} |"
            rows.append(f"| {name} | {shown} | {r['num_envs']} | {r['env_steps_per_s']:,.0f} | {r['ms_per_step']:.2f} |{cells}")
            print(rows[-1], flush=True)
    stats = subprocess.run([sys.executable, os.path.abspath(__file__), "--hlo-only", "--env", args.env,
                            "--num-envs", str(args.num_envs[-1])], capture_output=True, text=True)
    if stats.returncode != 0:
        raise RuntimeError(f"--hlo-only failed:\n{stats.stderr.strip()[-2000:]}")
    import report
    lines = [*report.header("MJX step cost"), *rows, "", "## What one compiled vectorised step contains", "",
             stats.stdout.strip(), ""]
    print("\n" + "\n".join(lines))
    report.write(args.out, lines)


if __name__ == "__main__":
    main()

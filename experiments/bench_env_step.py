"""Why does an MJX step cost what it costs? Raw stepping rate under XLA flag variants, plus a count
of what one compiled vectorised step launches (kernels, while loops, host round trips).

    python experiments/bench_env_step.py --env ant --num-envs 1024 4096 --out experiments/results/env_step.md

Each flag variant runs in its own subprocess (XLA reads XLA_FLAGS once, at start-up).
"""
from __future__ import annotations

import argparse
import datetime
import os
import re
import subprocess
import sys

import provenance

VARIANTS = {
    "default": "",
    "triton_gemm_any": "--xla_gpu_triton_gemm_any=true",
    "no_command_buffer": "--xla_gpu_enable_command_buffer=",
    "command_buffer_while": "--xla_gpu_enable_command_buffer=FUSION,CUBLAS,CUBLASLT,CUSTOM_CALL,CUDNN,WHILE,CONDITIONAL",
}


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
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--env", default="ant")
    p.add_argument("--num-envs", nargs="+", type=int, default=[1024, 4096])
    p.add_argument("--steps", type=int, default=50)
    p.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    p.add_argument("--out", default=None)
    p.add_argument("--hlo-only", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.hlo_only:
        print(hlo_stats(args.env, args.num_envs[0]))
        return

    here = os.path.dirname(os.path.abspath(__file__))
    rows = ["| variant | XLA_FLAGS | num_envs | env steps/s | ms per vectorised step |", "|---|---|---|---|---|"]
    for name in args.variants:
        env = dict(os.environ, XLA_FLAGS=(os.environ.get("XLA_FLAGS", "") + " " + VARIANTS[name]).strip())
        cmd = [sys.executable, os.path.join(here, "bench_train.py"), "--section", "env", "--envs", args.env,
               "--sizes", *map(str, args.num_envs), "--steps", str(args.steps)]
        proc = subprocess.run(cmd, env=env, capture_output=True, text=True)
        found = re.findall(r"^\| \S+ \| (\d+) \| ([\d,]+) \| ([\d.]+) \|", proc.stdout, re.M)
        if not found:
            tail = (proc.stderr or proc.stdout).strip().splitlines()[-1:] or ["no output"]
            rows.append(f"| {name} | `{VARIANTS[name]}` | - | failed: {tail[0][:120]} | - |")
        for n, rate, ms in dict.fromkeys(found):
            rows.append(f"| {name} | `{VARIANTS[name] or '(none)'}` | {n} | {rate} | {ms} |")
        print(rows[-1], flush=True)
    stats = subprocess.run([sys.executable, os.path.abspath(__file__), "--hlo-only", "--env", args.env,
                            "--num-envs", str(args.num_envs[-1])], capture_output=True, text=True)
    import jax
    report = "\n".join([
        f"# MJX step cost: {datetime.date.today()}, commit {provenance.commit()}, device {jax.devices()[0].device_kind}, "
        f"jax {jax.__version__}",
        f"command: python {' '.join(sys.argv)}", "", *rows, "",
        "## What one compiled vectorised step contains", "", stats.stdout.strip() or stats.stderr.strip()[-500:], ""])
    print("\n" + report)
    if args.out:
        with open(args.out, "w") as f:
            f.write(report + "\n")


if __name__ == "__main__":
    main()

"""How long a run waits for its programs (init, run_chunk, evaluate) to compile: one after another (as
`pddpg_jax.run` did before `pddpg_jax.programs`), or all at once in threads (as it does now).

Each measurement is a fresh Python process (nothing cached in memory) with JAX's persistent
compilation cache off, the two ways taking turns, so both see the same machine:

    python experiments/bench_startup.py --env ant --repeats 2 --out experiments/results/startup.md
    python experiments/bench_startup.py --env fast --overrides train.num_envs=8 --repeats 1   # CPU smoke run
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

import numpy as np

WAYS = ("one_after_another", "at_once")


def measure(way: str, overrides: list[str]) -> dict:
    """In this process: seconds to build the trainer and to compile its three programs, `way`."""
    import jax
    jax.config.update("jax_enable_compilation_cache", False)
    from pddpg_jax.cli_config import parse
    from pddpg_jax.programs import CompilingProgram
    from pddpg_jax.train import make_trainer

    t0 = time.perf_counter()
    trainer = make_trainer(parse(overrides)[0])
    key = jax.random.PRNGKey(0)
    shape = jax.eval_shape(trainer.init, key)
    programs = {"init": (jax.jit(trainer.init), (key,)),
                "run_chunk": (jax.jit(trainer.run_chunk, donate_argnums=0), (shape,)),
                "evaluate": (jax.jit(trainer.evaluate), (shape, key))}
    t1 = time.perf_counter()
    done = {}
    if way == "one_after_another":
        for name, (jitted, shapes) in programs.items():
            jitted.lower(*shapes).compile()
            done[name] = time.perf_counter() - t1
    else:
        pending = {name: CompilingProgram(jitted, *shapes, name=name) for name, (jitted, shapes) in programs.items()}
        for name, program in pending.items():
            program.compiled()
            done[name] = time.perf_counter() - t1
    return {"way": way, "build_s": t1 - t0, "compiled_s": time.perf_counter() - t1,
            **{f"{name}_ready_s": s for name, s in done.items()}}


def run_child(way: str, overrides: list[str]) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "JAX_COMPILATION_CACHE_DIR"}
    out = subprocess.run([sys.executable, __file__, "--child", way, "--overrides", *overrides], env=env,
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", default="ant")
    p.add_argument("--overrides", nargs="*", default=[], help="more key=value settings of the run")
    p.add_argument("--repeats", type=int, default=2, help="processes per way")
    p.add_argument("--out", default=None, help="markdown report")
    p.add_argument("--child", choices=WAYS, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.child:
        print(json.dumps(measure(args.child, args.overrides)))
        return 0
    import report
    overrides = [f"env={args.env}", *args.overrides]
    rows = []
    for i in range(args.repeats):
        for way in WAYS:
            rows.append(run_child(way, overrides))
            print(json.dumps(rows[-1]), flush=True)
    median = {way: {k: float(np.median([r[k] for r in rows if r["way"] == way])) for k in rows[0] if k != "way"}
              for way in WAYS}
    cols = [k for k in rows[0] if k != "way"]
    lines = report.header("bench_startup", f"run: `{' '.join(overrides)}`, {args.repeats} processes per way "
                                           "(median), persistent compilation cache off")
    lines += ["| way | " + " | ".join(c.replace("_", " ") for c in cols) + " |", "|---|" + "---|" * len(cols)]
    lines += [f"| {way} | " + " | ".join(f"{median[way][c]:.1f}" for c in cols) + " |" for way in WAYS]
    ratio = median["at_once"]["compiled_s"] / median["one_after_another"]["compiled_s"]
    lines += ["", f"all three compiled, at once / one after another: {ratio:.2f}", "",
              "Every process:", "", *(f"    {json.dumps(r)}" for r in rows)]
    print("\n".join(lines))
    report.write(args.out, lines)
    return 0


if __name__ == "__main__":
    sys.exit(main())

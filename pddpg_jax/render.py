"""`python -m pddpg_jax.render RUN_DIR [--out FILE.gif] [--steps N]`: a GIF of the trained policy.

Uses MuJoCo's renderer, which needs an OpenGL backend: set MUJOCO_GL=egl (NVIDIA) or
MUJOCO_GL=osmesa (software; Debian package libosmesa6). Without one it says so and exits 1.
"""
from __future__ import annotations

import argparse
import os
import sys
import warnings

import jax


def policy_trajectory(cfg, trainer, state, steps: int, seed: int = 0) -> tuple:
    """(env, pipeline states of one episode of the clean deterministic actor in a single env)."""
    from pddpg_jax import envs

    env = envs.make_env(cfg.env.name, cfg.env.backend, cfg.env.solver_iterations, cfg.env.ls_iterations)
    reset, step = jax.jit(env.reset), jax.jit(env.step)
    act = jax.jit(lambda obs: trainer.policy(state.agent.actor, state.normalizer, obs))

    s = reset(jax.random.PRNGKey(seed))
    trajectory = [s.pipeline_state]
    for _ in range(steps):
        s = step(s, act(s.obs))
        trajectory.append(s.pipeline_state)
        if float(s.done):
            break
    return env, trajectory


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m pddpg_jax.render", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run_dir")
    p.add_argument("--out", default=None, help="GIF path (default RUN_DIR/policy.gif)")
    p.add_argument("--steps", type=int, default=300)
    p.add_argument("--step", type=int, default=None, help="checkpoint step (default: latest)")
    p.add_argument("--width", type=int, default=320)
    p.add_argument("--height", type=int, default=240)
    args = p.parse_args(argv)
    from pddpg_jax.rundir import restore_or_exit
    cfg, trainer, state, step = restore_or_exit(args.run_dir, args.step)
    if not isinstance(cfg.env.name, str) or cfg.env.name == "fast":
        print(f"error: env {cfg.env.name!r} has no MuJoCo model to render", file=sys.stderr)
        return 2
    env, trajectory = policy_trajectory(cfg, trainer, state, args.steps)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # glfw warns before failing; the error below says it all
            frames = env.render(trajectory, height=args.height, width=args.width)
    except Exception as e:  # mujoco raises various errors when no GL context can be made
        backend = os.environ.get("MUJOCO_GL", "unset")
        print(f"error: MuJoCo could not render (MUJOCO_GL={backend}): {str(e).splitlines()[0] if str(e) else type(e).__name__}; "
              "set MUJOCO_GL=egl on an NVIDIA machine or MUJOCO_GL=osmesa with libosmesa6 installed", file=sys.stderr)
        return 1
    from PIL import Image
    out = args.out or os.path.join(args.run_dir, "policy.gif")
    images = [Image.fromarray(f) for f in frames]
    images[0].save(out, save_all=True, append_images=images[1:], duration=int(1000 * env.dt), loop=0)
    print(f"wrote {out}: {len(images)} frames of checkpoint {step:,}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""`python -m pddpg_jax.render RUN_DIR [--out FILE.gif] [--steps N]`: a GIF of the trained policy.

MuJoCo renders through the OpenGL backend that the environment variable MUJOCO_GL names:
  egl     headless, the one for servers: NVIDIA's driver on a GPU machine, Mesa's software renderer
          on a CPU (Debian/Ubuntu: apt install libegl1 libgl1)
  osmesa  headless software rendering (apt install libosmesa6)
  glfw    needs a display; MuJoCo's default when MUJOCO_GL is unset
pip installs none of the system libraries that egl and osmesa load. With MUJOCO_GL unset, glfw is
tried and, where it cannot start (no display), egl and then osmesa, each in a throwaway process; the
command then runs again with the first that works. When no backend works it prints one line saying
which failed and why, and exits 1 without writing anything.
"""
from __future__ import annotations

from pddpg_jax import guard  # first: a bad environment (MUJOCO_GL) is one line, not a traceback

import argparse
import contextlib
import ctypes
import os
import subprocess
import sys
import tempfile
import warnings

import jax

TRY = ("set MUJOCO_GL=egl (works on most Linux machines, CPU or NVIDIA; on a CPU it needs Mesa: apt install "
       "libegl1 libgl1) or MUJOCO_GL=osmesa with libosmesa6 installed")
FALLBACKS = ("egl", "osmesa")  # tried, in this order, when MUJOCO_GL is unset and MuJoCo's default cannot start
# The shared libraries each backend loads through PyOpenGL: one of each group (pip installs none of them).
_LIBRARIES = {"egl": (("libEGL.so.1",), ("libOpenGL.so.0", "libGL.so.1", "libGLESv2.so.2")),
              "osmesa": (("libOSMesa.so.8", "libOSMesa.so.6", "libOSMesa.so"),)}
_LINUX = sys.platform.startswith("linux")
_PROBE = "import mujoco; mujoco.Renderer(mujoco.MjModel.from_xml_string('<mujoco/>'), 8, 8).close()"


class NoGL(Exception):
    """MuJoCo cannot make an OpenGL context with the backend that MUJOCO_GL selects; str() says why, in one line."""


def _first_line(e: BaseException) -> str:
    lines = str(e).strip().splitlines()
    return lines[0].strip() if lines else type(e).__name__


def _label(backend: str | None) -> str:
    if backend is not None:
        return f"MUJOCO_GL={backend}"
    return f"{'glfw' if _LINUX else 'its default backend'} (MUJOCO_GL is unset)"


def why_not(backend: str, error: str) -> str:
    """A one-line reason a backend failed: the missing library or display where that is the cause, else `error`."""
    backend = backend.lower().strip()
    for group in _LIBRARIES.get(backend, ()):
        missing = []
        for name in group:
            try:
                ctypes.CDLL(name)
                break
            except OSError as e:
                missing.append(str(e))
        else:
            return missing[0]
    no_display = not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    if backend in ("", "glfw", "glx") and _LINUX and no_display:
        return "no display: DISPLAY and WAYLAND_DISPLAY are unset"
    if backend in ("disable", "disabled", "off", "false", "0"):
        return "MuJoCo's rendering is disabled"
    return error


@contextlib.contextmanager
def _c_stderr():
    """Collects what C libraries write to file descriptor 2 (Mesa's "libEGL warning: ..." lines) meanwhile."""
    sys.stderr.flush()
    with tempfile.TemporaryFile() as f:
        saved = os.dup(2)
        os.dup2(f.fileno(), 2)
        captured = []
        try:
            yield captured
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            f.seek(0)
            captured.append(f.read().decode(errors="replace"))


def open_renderer(mj_model, height: int, width: int):
    """A mujoco.Renderer with the backend that MUJOCO_GL selected when mujoco was imported; NoGL if none can start."""
    backend = os.environ.get("MUJOCO_GL", "")
    error = None
    with warnings.catch_warnings(record=True) as caught, _c_stderr() as c_stderr:  # glfw warns, Mesa prints
        warnings.simplefilter("always")
        try:
            import mujoco
            renderer = mujoco.Renderer(mj_model, height=height, width=width)
        except Exception as e:  # mujoco raises ImportError, FatalError, RuntimeError... when no GL context can be made
            error = _first_line(e)
    if error is None:
        sys.stderr.write(c_stderr[0])  # what the libraries said on the way to a working context
        return renderer
    glfw = [str(w.message) for w in caught if type(w.message).__name__ == "GLFWError"]
    said = [line.strip() for line in c_stderr[0].splitlines() if line.strip()]
    raise NoGL(why_not(backend, glfw[0] if glfw else f"{error} ({said[0]})" if said else error))


def probe(backend: str, timeout: float = 120) -> str | None:
    """None if MuJoCo can make an OpenGL context with MUJOCO_GL=backend, else why not. Runs in a new process:
    the backend is fixed once mujoco is imported."""
    try:
        p = subprocess.run([sys.executable, "-c", _PROBE], env={**os.environ, "MUJOCO_GL": backend},
                           capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return f"no context after {timeout:.0f} s"
    if p.returncode == 0:
        return None
    lines = [line.strip() for line in p.stderr.splitlines() if line.strip()]
    error = lines[-1].split(": ", 1)[-1] if lines else f"exit code {p.returncode}"  # "ImportError: why" -> "why"
    said = lines[0] if lines and not lines[0].startswith("Traceback") else None  # a C library's complaint
    return why_not(backend, f"{error} ({said})" if said else error)


def make_env(cfg):
    from pddpg_jax import envs
    return envs.make_env(cfg.env.name, cfg.env.backend, cfg.env.solver_iterations, cfg.env.ls_iterations)


def policy_trajectory(cfg, trainer, state, steps: int, seed: int = 0, env=None) -> tuple:
    """(env, pipeline states of one episode of the clean deterministic actor in a single env)."""
    env = make_env(cfg) if env is None else env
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


def render_frames(renderer, mj_model, trajectory) -> list:
    """One RGB array per pipeline state, from MuJoCo's free camera."""
    import mujoco
    data = mujoco.MjData(mj_model)
    frames = []
    for s in trajectory:
        data.qpos, data.qvel = s.q, s.qd
        mujoco.mj_forward(mj_model, data)
        renderer.update_scene(data, camera=-1)
        frames.append(renderer.render())
    return frames


def write_gif(frames, path: str, frame_ms: int) -> None:
    """Written beside `path` and renamed into place: a stop (at once: stopping.py) leaves no half-written GIF."""
    from PIL import Image
    images = [Image.fromarray(f) for f in frames]
    partial = f"{path}.partial"
    images[0].save(partial, format="GIF", save_all=True, append_images=images[1:], duration=frame_ms, loop=0)
    os.replace(partial, path)


def main(argv=None, *, rerun_with_fallback: bool = False) -> int:
    """The command. rerun_with_fallback (the command line only): with MUJOCO_GL unset and MuJoCo's default backend
    unable to start, replace this process by the same command with the first fallback backend that works."""
    p = guard.ArgumentParser(prog="python -m pddpg_jax.render", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run_dir")
    p.add_argument("--out", default=None, help="GIF path (default RUN_DIR/policy.gif)")
    p.add_argument("--steps", type=int, default=300)
    p.add_argument("--step", type=int, default=None, help="checkpoint step (default: latest)")
    p.add_argument("--width", type=int, default=320)
    p.add_argument("--height", type=int, default=240)
    args = p.parse_args(argv)
    backend = os.environ.get("MUJOCO_GL")
    try:
        import mujoco  # noqa: F401  MuJoCo picks its GL backend here; a missing library can fail this import
    except Exception as e:
        print(f"error: MuJoCo cannot render with {_label(backend)}: {why_not(backend or '', _first_line(e))}; {TRY}",
              file=sys.stderr)
        return 1
    from pddpg_jax.rundir import restore_or_exit
    cfg, trainer, state, step = restore_or_exit(args.run_dir, args.step)
    if not isinstance(cfg.env.name, str) or cfg.env.name == "fast":
        print(f"error: env {cfg.env.name!r} has no MuJoCo model to render", file=sys.stderr)
        return 2
    if "/" in cfg.env.name:  # dmc/..., gymnax/...: their states are not Brax pipeline states
        print(f"error: env {cfg.env.name!r}: render draws Brax's envs only", file=sys.stderr)
        return 2
    env = make_env(cfg)
    mj_model = env.sys.mj_model
    max_w, max_h = mj_model.vis.global_.offwidth, mj_model.vis.global_.offheight
    if not (0 < args.width <= max_w and 0 < args.height <= max_h):
        print(f"error: --width {args.width} --height {args.height}: {cfg.env.name} renders at most {max_w} x {max_h}",
              file=sys.stderr)
        return 2
    try:
        renderer = open_renderer(mj_model, args.height, args.width)
    except NoGL as e:
        if backend is None and rerun_with_fallback and _LINUX:
            failures = {"glfw": str(e)}
            for fallback in FALLBACKS:
                failures[fallback] = probe(fallback)
                if failures[fallback] is None:
                    print(f"MUJOCO_GL is unset and MuJoCo's default, glfw, cannot start ({e}); rendering with "
                          f"MUJOCO_GL={fallback}", flush=True)
                    os.execve(sys.executable, [sys.executable, "-m", "pddpg_jax.render", *sys.argv[1:]],
                              {**os.environ, "MUJOCO_GL": fallback})
            tried = "; ".join(f"{b}: {why}" for b, why in failures.items())
            print(f"error: MuJoCo cannot render: MUJOCO_GL is unset and no backend starts ({tried}); {TRY}",
                  file=sys.stderr)
        else:
            print(f"error: MuJoCo cannot render with {_label(backend)}: {e}; {TRY}", file=sys.stderr)
        return 1
    try:
        env, trajectory = policy_trajectory(cfg, trainer, state, args.steps, env=env)
        frames = render_frames(renderer, mj_model, trajectory)
    finally:
        renderer.close()  # before interpreter shutdown, where osmesa's context cannot be freed quietly
    out = args.out or os.path.join(args.run_dir, "policy.gif")
    write_gif(frames, out, int(1000 * env.dt))
    print(f"wrote {out}: {len(frames)} frames of checkpoint {step:,}")
    return 0

"""`python -m pddpg_jax.render`: a GIF of the trained policy; the command lives in pddpg_jax/commands/render.py."""
import pddpg_jax.guard  # noqa: F401  first: a bad environment (MUJOCO_GL) is one line, not a traceback

if __name__ == "__main__":
    from pddpg_jax import stopping
    stopping.stop_at_once_while_starting("stopped; nothing was written")  # never a KeyboardInterrupt in a compile
    from pddpg_jax.commands.render import main
    raise SystemExit(main(rerun_with_fallback=True))

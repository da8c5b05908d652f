"""`python -m pddpg_jax.evaluate`: a checkpoint's eval return; the command lives in pddpg_jax/commands/evaluate.py
(the evaluation itself in pddpg_jax/evaluation.py)."""
import pddpg_jax.guard  # noqa: F401  first: a bad environment (MUJOCO_GL) is one line, not a traceback

if __name__ == "__main__":
    from pddpg_jax import stopping
    stopping.stop_at_once_while_starting("stopped; nothing was written")  # never a KeyboardInterrupt in a compile
    from pddpg_jax.commands.evaluate import main
    raise SystemExit(main())

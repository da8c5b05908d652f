"""`python -m pddpg_jax.run`: the training command, which lives in pddpg_jax/commands/run.py."""
import pddpg_jax.guard  # noqa: F401  first: a bad environment (MUJOCO_GL) is one line, not a traceback

if __name__ == "__main__":
    from pddpg_jax import stopping
    stopping.stop_at_once_while_starting()  # a Ctrl-C during the imports below: one line, exit 130
    from pddpg_jax.commands.run import main
    raise SystemExit(main())

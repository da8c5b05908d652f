"""`python -m pddpg_jax.run`: the training command, which lives in pddpg_jax/commands/run.py."""
import pddpg_jax.commands.guard  # noqa: F401  first: a bad environment (MUJOCO_GL) is one line, not a traceback

if __name__ == "__main__":
    from pddpg_jax.commands.run import main
    raise SystemExit(main())

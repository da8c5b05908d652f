"""`python -m pddpg_jax.plot`: the paper's figures and summary.md for any set of runs; the command lives in
pddpg_jax/commands/plot.py (the figures and statistics themselves in pddpg_jax/plotting.py)."""
import pddpg_jax.guard  # noqa: F401  first: a bad environment (MUJOCO_GL) is one line, not a traceback

if __name__ == "__main__":
    from pddpg_jax.commands.plot import main
    raise SystemExit(main())

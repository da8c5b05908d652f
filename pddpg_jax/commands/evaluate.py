"""`python -m pddpg_jax.evaluate RUN_DIR [--step N] [--seed S]`: the eval return of a run's newest intact
(or chosen) checkpoint."""
from __future__ import annotations

from pddpg_jax import guard  # first: a bad environment (MUJOCO_GL) is one line, not a traceback


import jax


def main(argv=None) -> int:
    """python -m pddpg_jax.evaluate RUN_DIR [--step N] [--seed S]: eval return of a checkpoint."""
    from pddpg_jax.rundir import restore_or_exit

    p = guard.ArgumentParser(prog="python -m pddpg_jax.evaluate", description=main.__doc__)
    p.add_argument("run_dir")
    p.add_argument("--step", type=int, default=None, help="checkpoint step (default: latest)")
    p.add_argument("--seed", type=int, default=0, help="seed of the evaluation episodes")
    args = p.parse_args(argv)
    cfg, trainer, state, step = restore_or_exit(args.run_dir, args.step)
    result = jax.device_get(jax.jit(trainer.evaluate)(state, jax.random.PRNGKey(args.seed)))
    print(f"{cfg.env.name} checkpoint {step:,}: eval return {float(result['eval_return']):.2f} "
          f"+- {float(result['eval_return_std']):.2f} over {cfg.train.num_eval_envs} episodes")
    return 0

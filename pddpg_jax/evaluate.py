"""`python -m pddpg_jax.evaluate RUN_DIR`: the eval return of a run's latest (or chosen) checkpoint."""
import argparse

import jax

from pddpg_jax.checkpoint import restore_run_or_exit


def main(argv=None) -> int:
    """python -m pddpg_jax.evaluate RUN_DIR [--step N] [--seed S]: eval return of a checkpoint."""
    p = argparse.ArgumentParser(prog="python -m pddpg_jax.evaluate", description=main.__doc__)
    p.add_argument("run_dir")
    p.add_argument("--step", type=int, default=None, help="checkpoint step (default: latest)")
    p.add_argument("--seed", type=int, default=0, help="seed of the evaluation episodes")
    args = p.parse_args(argv)
    cfg, trainer, state, step = restore_run_or_exit(args.run_dir, args.step)
    result = jax.device_get(jax.jit(trainer.evaluate)(state, jax.random.PRNGKey(args.seed)))
    print(f"{cfg.env.name} checkpoint {step:,}: eval return {float(result['eval_return']):.2f} "
          f"+- {float(result['eval_return_std']):.2f} over {cfg.train.num_eval_envs} episodes")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

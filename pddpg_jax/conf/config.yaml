# Resolved by `python -m pddpg_jax.run`. Every option and its default comes from the dataclasses
# (pddpg_jax/config.py and cli_config.RunOptions), given to Hydra as the config `base`; the groups
# below set only what they name over it, in this order: env (an env's own MJX defaults: its group in
# pddpg_jax/env_registry.py, or its recipe env/<name>.yaml), noise/, algo/, then preset/ (paper:
# baselines' DDPG, overriding every field an env group may set) and its per-env specialisation
# preset_env/<preset>_<env>.yaml where one exists.
defaults:
  - base
  - _self_
  - env: ant
  - noise: adaptive
  - algo: pddpg
  - preset: mjx
  - optional preset_env: ${preset}_${env}

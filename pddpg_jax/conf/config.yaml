# Resolved by `python -m pddpg_jax.run`. Every option and its default comes from the dataclasses
# (pddpg_jax/config.py and cli_config.RunOptions), given to Hydra as the config `base`; the groups
# below (env/, noise/, algo/) set only what they name over it.
defaults:
  - base
  - _self_
  - env: ant
  - noise: adaptive
  - algo: pddpg

# @package _global_
# preset=paper on dmc/pendulum_swingup: the action repeat of Playground's config (its group: pddpg_jax/env_registry.py).
env:
  action_repeat: 4

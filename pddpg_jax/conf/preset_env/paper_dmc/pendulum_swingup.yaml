# @package _global_
# preset=paper on dmc/pendulum_swingup: the action repeat of Playground's config (env/dmc/pendulum_swingup.yaml).
env:
  action_repeat: 4

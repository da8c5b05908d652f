# @package _global_
# Plain DDPG: uniform replay (the same program otherwise).
replay:
  prioritized: false

# @package _global_
# Brax's physics-free toy env, for tests and smoke runs.
env:
  name: fast
  episode_length: 100

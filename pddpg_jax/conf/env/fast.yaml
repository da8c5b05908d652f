# @package _global_
# Brax's physics-free toy env, for tests and smoke runs.
env:
  name: fast
  episode_length: 100
  action_repeat: 1
  backend: mjx
  solver_iterations: 0   # MJX constraint solver (0: the env's own)
  ls_iterations: 0

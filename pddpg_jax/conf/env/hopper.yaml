# @package _global_
env:
  name: hopper
  episode_length: 1000
  action_repeat: 1
  backend: mjx
  solver_iterations: 0   # MJX constraint solver (0: the env's own)
  ls_iterations: 0

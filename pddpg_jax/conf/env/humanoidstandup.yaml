# @package _global_
env:
  name: humanoidstandup
  # 4 line-search steps instead of MuJoCo's 50, the solver's 8 iterations kept: the same trajectories
  # under random actions to float precision, and fewer solver steps (experiments/results/env_step.md)
  ls_iterations: 4

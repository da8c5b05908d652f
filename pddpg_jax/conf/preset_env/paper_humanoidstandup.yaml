# @package _global_
# preset=paper on humanoidstandup: 4 line-search steps, its 8 solver iterations kept (the same
# random-action trajectories to 2.5e-8 of a step: experiments/results/env_step.md).
env:
  ls_iterations: 4

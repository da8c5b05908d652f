# @package _global_
# preset=paper on walker2d: 4 line-search steps instead of MuJoCo's 50, its 4 solver iterations kept.
# Random-action rollouts gave the same trajectories to float precision (experiments/solver_check.py,
# experiments/results/env_step.md), so the physics the comparison runs on is unchanged; the step is cheaper.
env:
  ls_iterations: 4

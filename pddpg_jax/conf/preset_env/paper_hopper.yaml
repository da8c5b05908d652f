# @package _global_
# preset=paper on hopper: 4 line-search steps instead of MuJoCo's 50, its 4 solver iterations kept.
# Random-action rollouts gave the same trajectories to float precision (experiments/solver_check.py,
# experiments/results/env_step.md), so the physics the comparison runs on is unchanged; the step is cheaper.
env:
  ls_iterations: 4
# 400 envs a run (U = 200: still 0.5 updates per env step; one chunk, 5 iterations, still one epoch), chosen from
# the grid timed at 400 and 200 envs a run on an H100 (8 variants x 10 seeds, experiments/results/profile_tasks/):
# 391 ms an epoch at 400 (200: 412); projected 472 s with 10 evaluations. With per-episode perturbations
# (noise.perturbed_copy=false) the envs per run change only how the same updates are batched, not what parameter
# noise does.
train:
  num_envs: 400
  updates_per_iteration: 200
  iterations_per_chunk: 5

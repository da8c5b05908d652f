# @package _global_
# 400 envs a run (U = 200: still 0.5 updates per env step; one chunk, 5 iterations, still one epoch), chosen from
# the grid timed at 400 and 200 envs a run on an H100 (8 variants x 10 seeds, experiments/results/profile_tasks/):
# 399 ms an epoch at 400 (200: 411); projected 467 s. With per-episode perturbations (noise.perturbed_copy=false)
# the envs per run change only how the same updates are batched, not what parameter noise does.
train:
  num_envs: 400
  updates_per_iteration: 200
  iterations_per_chunk: 5

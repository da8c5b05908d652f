# @package _global_
# gymnax's MountainCarContinuous-v0: 999-step episodes (gymnax's max_steps_in_episode); reaching the
# flag terminates (+100), every step costs 0.1 a^2, so action noise that gives up pushing learns to stand
# still: the classic case for parameter noise (noise=adaptive, the default).
# Not yet tuned (no sweep has run on it): the Pendulum-v1 group's small settings, with a longer budget.
env:
  name: gymnax/MountainCarContinuous-v0
  episode_length: 999
agent:
  actor_hidden: [64, 64]
  critic_hidden: [64, 64]
  gamma: 0.99
  tau: 0.05
  actor_lr: 3.0e-4
replay:
  capacity: 100000
train:
  total_steps: 100000
  num_envs: 8
  updates_per_iteration: 4
  batch_size: 128
  learning_starts: 1000
  iterations_per_chunk: 250
  eval_every_chunks: 4
  num_eval_envs: 8

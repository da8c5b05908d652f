# @package _global_
# gymnax's Pendulum-v1: 200-step episodes (gymnax's max_steps_in_episode), no termination, torque in [-2, 2].
# Small defaults from a sweep on a 2-core CPU (experiments/results/defaults/gymnax_pendulum): 2 seeds of
# actor lr 3e-4 / 1e-3 x tau 0.005 / 0.05 all came within -120..-170 of the best return by 8k-10k env
# steps (untrained: about -1,200); the sweep's base config is below.
env:
  name: gymnax/Pendulum-v1
  episode_length: 200
agent:
  actor_hidden: [64, 64]
  critic_hidden: [64, 64]
  gamma: 0.99
  tau: 0.05
  actor_lr: 3.0e-4
replay:
  capacity: 100000
train:
  total_steps: 20000
  num_envs: 8
  updates_per_iteration: 4
  batch_size: 128
  learning_starts: 1000
  iterations_per_chunk: 250
  eval_every_chunks: 1
  num_eval_envs: 8

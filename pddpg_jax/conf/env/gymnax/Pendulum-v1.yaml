# @package _global_
# gymnax's Pendulum-v1: 200-step episodes (gymnax's max_steps_in_episode), no termination, torque in [-2, 2].
# Small defaults from a sweep on the 2-core CPU (experiments/results/defaults/gymnax_pendulum/sweep.md:
# actor lr 3e-4, 1e-3 x tau 0.005, 0.05, 2 seeds each, over the rest below): at 8k env steps every
# variant's mean eval return was -143 to -169 (untrained: -1,044 to -1,243); tau 0.05 got there by 6k
# (-154 with lr 3e-4, -158 with 1e-3; tau 0.005: -296 and -396); at 12k, -114 to -202.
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

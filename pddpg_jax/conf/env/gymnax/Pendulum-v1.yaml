# @package _global_
# gymnax's Pendulum-v1: 200-step episodes (gymnax's max_steps_in_episode), no termination, torque in [-2, 2].
env:
  name: gymnax/Pendulum-v1
  episode_length: 200

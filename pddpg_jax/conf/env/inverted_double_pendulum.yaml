# @package _global_
env:
  name: inverted_double_pendulum
  episode_length: 1000
  action_repeat: 1
  backend: mjx

# @package _global_
env:
  name: inverted_pendulum
  episode_length: 1000
  action_repeat: 1
  backend: mjx

# @package _global_
env:
  name: halfcheetah
  episode_length: 1000
  action_repeat: 1
  backend: mjx

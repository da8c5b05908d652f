# @package _global_
env:
  name: humanoidstandup
  episode_length: 1000
  action_repeat: 1
  backend: mjx

# @package _global_
env:
  name: hopper

# @package _global_
env:
  name: humanoid

# @package _global_
env:
  name: halfcheetah

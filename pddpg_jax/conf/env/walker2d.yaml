# @package _global_
env:
  name: walker2d

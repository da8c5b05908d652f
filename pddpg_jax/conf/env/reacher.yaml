# @package _global_
env:
  name: reacher

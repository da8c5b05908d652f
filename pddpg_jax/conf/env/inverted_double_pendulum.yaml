# @package _global_
env:
  name: inverted_double_pendulum

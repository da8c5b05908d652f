# @package _global_
env:
  name: inverted_pendulum

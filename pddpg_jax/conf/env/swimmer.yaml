# @package _global_
env:
  name: swimmer

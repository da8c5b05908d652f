# @package _global_
env:
  name: ant

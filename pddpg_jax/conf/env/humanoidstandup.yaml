# @package _global_
env:
  name: humanoidstandup

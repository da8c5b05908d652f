# @package _global_
env:
  name: pusher

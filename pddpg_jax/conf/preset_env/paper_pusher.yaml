# @package _global_
# preset=paper on pusher: Gymnasium's time limit for pusher.
env:
  episode_length: 100

# @package _global_
# preset=paper on reacher: Gymnasium's time limit for reacher.
env:
  episode_length: 50

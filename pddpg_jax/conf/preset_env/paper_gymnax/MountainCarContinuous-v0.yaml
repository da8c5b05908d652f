# @package _global_
# preset=paper on gymnax/MountainCarContinuous-v0: its time limit (gymnax's, as Gymnasium's).
env:
  episode_length: 999

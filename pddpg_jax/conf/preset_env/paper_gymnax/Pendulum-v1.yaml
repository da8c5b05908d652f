# @package _global_
# preset=paper on gymnax/Pendulum-v1: its time limit (gymnax's, as Gymnasium's Pendulum-v1).
env:
  episode_length: 200

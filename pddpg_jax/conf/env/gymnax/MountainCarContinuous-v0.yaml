# @package _global_
# gymnax's MountainCarContinuous-v0: 999-step episodes (gymnax's max_steps_in_episode); reaching the
# flag terminates (+100), every step costs 0.1 a^2.
env:
  name: gymnax/MountainCarContinuous-v0
  episode_length: 999

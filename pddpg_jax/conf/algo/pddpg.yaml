# @package _global_
# Prioritized DDPG: proportional prioritized replay with IS weights.
replay:
  prioritized: true

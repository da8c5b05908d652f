# @package _global_
# DM Control Suite's HopperHop (MuJoCo Playground, MJX): 1,000-step episodes, no termination.
# Episode length, action repeat, discount and budget are Playground's own (its env config and its
# off-policy config, config/dm_control_suite_params.brax_sac_config); so are num_envs, batch, updates
# per step and the warm-up. Not yet tuned on a GPU.
env:
  name: dmc/hopper_hop
  episode_length: 1000
  action_repeat: 1
agent:
  gamma: 0.99
train:
  total_steps: 10000000
  num_envs: 128
  batch_size: 512
  updates_per_iteration: 8
  learning_starts: 8192

choices:
  env: gymnax/Pendulum-v1
  noise: none
  algo: ddpg
  preset: paper
seed: 0
resume: null
env:
  name: gymnax/Pendulum-v1
  episode_length: 200
  action_repeat: 1
  backend: mjx
  reset: fresh
  solver_iterations: 0
  ls_iterations: 0
noise:
  kind: none
  sigma: 0.2
  ou_theta: 0.15
  ou_dt: 0.01
  ou_mu: 0.0
  delta: 0.2
  adapt_every: 50
  adapt_factor: 1.01
  perturbed_copy: false
  adapt_batch: uniform
  env_scale_min: 1.0
replay:
  prioritized: false
  capacity: 1000000
  alpha: 0.6
  beta0: 0.4
  eps: 1.0e-06
  weights_max: buffer
  method: blocks
  final_obs_every: 10
agent:
  actor_hidden:
  - 64
  - 64
  critic_hidden:
  - 64
  - 64
  critic_action_layer: 1
  activation: relu
  layer_norm: true
  actor_after_critic: false
  gamma: 0.99
  tau: 0.01
  actor_lr: 0.0001
  critic_lr: 0.001
  critic_l2: 0
  reward_scale: 1.0
  normalize_observations: true
  obs_var_floor: 0.01
  initializers: tf
  bootstrap_time_limits: false
  obs_clip: 5.0
  max_grad_norm: 0.0
  n_step: 1
  clipped_double_q: false
  matmul_precision: float32
train:
  total_steps: 40000
  num_envs: 80
  updates_per_iteration: 40
  batch_size: 64
  learning_starts: 0
  iterations_per_chunk: 25
  num_eval_envs: 16
  eval_every_chunks: 100
  epoch_steps: 2000
run:
  dir: /tmp/pend/l2zero/ddpg-none/seed0
  quiet: false
  devices: 0
  checkpoint_every: 25000000
  keep_checkpoints: 3
  save_buffer: last
  tensorboard: true
  plot: true

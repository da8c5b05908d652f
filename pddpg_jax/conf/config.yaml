# Resolved by `python -m pddpg_jax.run`; every field can be overridden as section.field=value.
# The values below come first, so the groups (env/, noise/, algo/) set what they name over them.
defaults:
  - _self_
  - env: ant
  - noise: adaptive
  - algo: pddpg

seed: 0
resume: null            # a run directory to continue

env:                    # each env/ group sets env.name (and fast a shorter episode)
  episode_length: 1000
  action_repeat: 1
  backend: mjx
  solver_iterations: 0  # MJX constraint solver iterations (0: the env's own)
  ls_iterations: 0      # its line-search steps (0: the env's own)

train:
  total_steps: 60000000
  num_envs: 1024
  updates_per_iteration: 8
  batch_size: 4096
  learning_starts: 100000
  iterations_per_chunk: 100
  num_eval_envs: 16
  eval_every_chunks: 20
  epoch_steps: 2000
  devices: 0            # split the envs over this many devices (0: all local)

replay:
  capacity: 1000000
  alpha: 0.6
  beta0: 0.4
  eps: 1.0e-06
  method: cumsum        # or tree (sum tree); cumsum measured faster on an H100

agent:
  actor_hidden: [256, 256]
  critic_hidden: [256, 256]
  activation: relu
  layer_norm: null      # null: on exactly when noise=adaptive
  gamma: 0.97          # baselines used 0.99; 0.97 learns ant stably (experiments/results/train.md)
  tau: 0.005
  actor_lr: 3.0e-05     # baselines used 1e-4
  critic_lr: 0.001
  critic_l2: 0.0
  reward_scale: 1.0
  normalize_observations: true
  obs_clip: 5.0
  max_grad_norm: 0.0

run:
  dir: null             # default: runs/<env>-<algo>-<noise>-<timestamp>
  quiet: false          # no progress bar; one log line per evaluation
  checkpoint_every: 25000000  # env steps between checkpoints (0: only at the end)
  keep_checkpoints: 3
  save_buffer: true     # include the replay buffer in checkpoints (exact resume)
  tensorboard: true
  plot: true

# @package _global_
# preset=paper: the paper's code base, OpenAI baselines' DDPG of 2018 (baselines/ddpg: main.py's
# defaults, models.py, ddpg.py, training.py) and, for prioritized replay, baselines' deepq. Every
# field an env group may set is set here, so the preset means the same for every env; only
# env.name and Gymnasium's episode lengths (preset_env/paper_<env>.yaml) differ.
# Left as they are, each small (docs/paper.md, "Differences from baselines"): LayerNorm epsilon 1e-6 (TF contrib's
# layer_norm: 1e-12); Adam's epsilon added after bias correction (optax; MpiAdam adds it to the raw sqrt(v));
# stratified PER draws (deepq 2018: i.i.d. proportional); uniform draws from every stored slot (baselines'
# Memory.sample: slots 1 to n - 2).
agent:
  actor_hidden: [64, 64]      # models.py Actor: Dense(64) -> LayerNorm -> relu, twice, then tanh
  critic_hidden: [64, 64]     # models.py Critic: the same, then Dense(1)
  critic_action_layer: 1      # models.py Critic: the action is concatenated after the first layer
  activation: relu
  layer_norm: true            # main.py --layer-norm (default True), whatever the noise type
  actor_after_critic: false   # ddpg.py train(): both gradients in one session run, then both Adam steps
  gamma: 0.99                 # main.py --gamma
  tau: 0.01                   # training.py train(tau=0.01)
  actor_lr: 1.0e-4            # main.py --actor-lr
  critic_lr: 1.0e-3           # main.py --critic-lr
  critic_l2: 1.0e-2           # main.py --critic-l2-reg; ddpg.py: tc.layers.l2_regularizer = 1e-2 * sum(W^2) / 2
                              # over critic kernels ('output' not in the name: models.py names none so)
  reward_scale: 1.0           # main.py --reward-scale
  normalize_observations: true  # main.py --normalize-observations
  obs_clip: 5.0               # ddpg.py DDPG(observation_range=(-5., 5.))
  obs_var_floor: 1.0e-2       # common/mpi_running_mean_std.py: std = sqrt(max(var, 1e-2))
  initializers: tf            # models.py: tf.layers.dense's glorot-uniform kernels and zero biases; the last
                              # layers' kernels random_uniform_initializer(-3e-3, 3e-3), their biases zero
  bootstrap_time_limits: false  # ddpg/training.py stores gym's done (time limits included) as terminal (terminal1)
  matmul_precision: float32   # TF's float32 matmuls (JAX's default is TF32 on an H100)
  max_grad_norm: 0.0          # main.py --clip-norm None
  n_step: 1                   # ddpg.py: one-step TD targets
  clipped_double_q: false     # models.py: one critic
noise:
  sigma: 0.2                  # main.py --noise-type adaptive-param_0.2 (normal_0.2 and ou_0.2 for the others)
  delta: 0.2                  # AdaptiveParamNoiseSpec(initial_stddev=0.2, desired_action_stddev=0.2)
  adapt_factor: 1.01          # noise.py AdaptiveParamNoiseSpec(adoption_coefficient=1.01)
  adapt_every: 50             # training.py param_noise_adaption_interval=50 (train steps), before that step's update
  adapt_batch: uniform        # ddpg.py adapt_param_noise(): self.memory.sample(batch_size), baselines' uniform Memory
  perturbed_copy: false       # each env holds its direction eps for its episode (drawn at its start, as ddpg.py's
                              # reset() -> perturb_policy_ops) and acts with the current actor and sigma. Baselines'
                              # held copy is at most ~500 updates old; at 80 envs x U=40 it would be up to 40,000 and
                              # act ~3.6 delta from the current actor (measured: docs/paper.md, "Parameter noise")
  ou_theta: 0.15              # noise.py OrnsteinUhlenbeckActionNoise(theta=.15, dt=1e-2)
  ou_dt: 0.01
  ou_mu: 0.0
  env_scale_min: 1.0          # one noise std for every rollout
replay:
  capacity: 1000000           # main.py Memory(limit=int(1e6))
  alpha: 0.6                  # deepq prioritized_replay_alpha
  beta0: 0.4                  # deepq prioritized_replay_beta0, annealed to 1 (here: at the last update)
  eps: 1.0e-06                # deepq prioritized_replay_eps
  method: blocks              # cumsum's draws (but a few in 10^6 moved a block by rounding: tests/test_replay.py), without a pass over the buffer per update
train:
  total_steps: 2000000        # the paper's 1,000 epochs
  epoch_steps: 2000           # main.py --nb-epoch-cycles 20 x --nb-rollout-steps 100
  batch_size: 64              # main.py --batch-size
  num_envs: 80                # vectorised: 80 envs and U = 40 keep main.py's 50 updates (--nb-train-steps)
  updates_per_iteration: 40   # per 100 env steps (--nb-rollout-steps), and 25 iterations are one epoch
  iterations_per_chunk: 25    # one chunk = one epoch: the curves are logged per epoch, as training.py does
  learning_starts: 0          # no random warm-up: training.py acts with the (perturbed) policy from step one
  eval_every_chunks: 100      # ours: every 100 epochs (and after the last), 16 deterministic episodes, each ending
                              # when all have; hopper's grid: 3.8 s a call on an H100, 10 calls ~6% of the task
  num_eval_envs: 16
env:
  episode_length: 1000        # Gymnasium's time limits (reacher 50, pusher 100: preset_env/)
  action_repeat: 1
  reset: fresh                # gym envs start every episode from a new random state
  solver_iterations: 0        # each env's own MJX solver
  ls_iterations: 0

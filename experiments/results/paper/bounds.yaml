# Fixed per-task bounds of the paper report's normalised scores (experiments/paper_report.py):
#   normalised = (score - random) / (reference - random)
# so 0 is a uniform-random policy and 1 the reference, on every task, whatever the runs did. They are
# written down before the grid runs and never taken from its runs (min-max over the runs would move
# with every seed and make a variant's score depend on the others').
#
# random: the mean return of a uniform-random policy (actions uniform in the env's control range),
#   as this harness runs the task under preset=paper (its solver settings, Gymnasium's episode
#   lengths), over 20 episodes: experiments/random_returns.py --episodes 20 (see `measured`;
#   random_std is the spread over episodes, so the mean's standard error is random_std / sqrt(20),
#   at most 1.7% of a task's span: reacher; 0.8% swimmer, below 0.2% elsewhere).
# reference: a fixed return that sets the task's scale: TD3's best-policy return on the Gym v2
#   version of the task (10 seeds, mean), from the README of tesslerc/TD3-JAX (commit 076cc58, its table
#   "Best policy per run"). It is a scale, not a
#   ceiling: MJX's tasks are Brax's ports, whose rewards and dynamics are close to Gym's but not the
#   same, so a normalised score above 1 is possible. humanoidstandup has no TD3-JAX figure: its
#   reference is a round 100,000, fixed here before any run (replace it only with a cited figure, and
#   only before the grid's results are read).
measured: "python experiments/random_returns.py --episodes 20 (seed 0), on a CPU (no GPU machine could be
  started), 2026-12-17, branch stats at a4adb93 (random_returns.py as committed in 694845e); brax 0.14.2,
  mujoco 4.1.0, jax 0.10.2"
tasks:
  halfcheetah:              {random: -293.43, random_std: 65.26, reference: 10411.0}
  hopper:                   {random: 17.05, random_std: 7.49, reference: 3691.5}
  walker2d:                 {random: 1.94, random_std: 4.73, reference: 4328.8}
  ant:                      {random: -9.39, random_std: 16.14, reference: 3505.4}
  reacher:                  {random: -42.34, random_std: 2.91, reference: -4.0}
  inverted_pendulum:        {random: 3.7, random_std: 1.62, reference: 1000.0}
  inverted_double_pendulum: {random: 170.24, random_std: 37.32, reference: 9350.6}
  humanoidstandup:          {random: 6029.26, random_std: 28.51, reference: 100000.0}
  humanoid:                 {random: 149.79, random_std: 36.78, reference: 4322.4}
  swimmer:                  {random: -0.37, random_std: 11.28, reference: 172.2}

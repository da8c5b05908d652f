overrides:
- env=hopper
variants:
- ddpg:none
- ddpg:gaussian
- ddpg:ou
- ddpg:adaptive
- pddpg:none
- pddpg:gaussian
- pddpg:ou
- pddpg:adaptive
seeds: 10

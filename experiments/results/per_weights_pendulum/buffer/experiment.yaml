overrides:
- env=gymnax/Pendulum-v1
- train.total_steps=40000
variants:
- pddpg:none
- ddpg:none
seeds: 5

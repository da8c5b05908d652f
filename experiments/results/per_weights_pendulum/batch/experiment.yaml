overrides:
- env=gymnax/Pendulum-v1
- train.total_steps=40000
- replay.weights_max=batch
variants:
- pddpg:none
seeds: 5

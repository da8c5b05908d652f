overrides:
- env=gymnax/Pendulum-v1
- train.total_steps=40000
- agent.critic_l2=0
variants:
- pddpg:none
- ddpg:none
seeds: 5

# @package noise
# Its options and their defaults: pddpg_jax/config.py, NoiseConfig (--help lists them).
kind: ou

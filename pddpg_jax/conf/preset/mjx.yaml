# @package _global_
# The fast MJX defaults: the library's (pddpg_jax/config.py) with each env group's own settings.

"""The env sources' adapters to the Brax `Env` interface that envs.vectorize wraps (its EpisodeWrapper sets
the time limit, AutoReset the fresh resets): brax_envs.py (Brax's own), dmc.py (MuJoCo Playground's DM
Control Suite on MJX) and gymnax_envs.py (gymnax's continuous-action classic tasks). Their names, and
which package each needs, are pddpg_jax.env_registry's; a source is imported only when one of its envs
is made.
"""

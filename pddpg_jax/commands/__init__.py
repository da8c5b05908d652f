"""The command-line tools that drive the library (`python -m pddpg_jax.<command>`) and what every
entry point shares. The library never imports this package."""

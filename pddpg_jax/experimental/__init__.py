"""Opt-in alternatives to core pieces, kept tested but used by nothing in the core (which never imports
this package): pass one in where the core takes a component, e.g. make_trainer(cfg, learner=fused.learner)."""

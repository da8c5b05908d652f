# @package _global_
# Not swept: inverted_pendulum's CPU recipe (conf/env/inverted_pendulum.yaml), not measured on reacher.
defaults:
  - inverted_pendulum
  - _self_
env:
  name: reacher

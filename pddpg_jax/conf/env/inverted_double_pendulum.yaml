# @package _global_
# Not swept: inverted_pendulum's CPU recipe (conf/env/inverted_pendulum.yaml); a 5-seed sweep of it was
# stopped after 2,000 env steps (experiments/results/quicklook/README.md).
defaults:
  - inverted_pendulum
  - _self_
env:
  name: inverted_double_pendulum

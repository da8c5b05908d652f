# @package noise
kind: adaptive
sigma: 0.2          # initial parameter-noise std
delta: 0.2          # desired action-space distance
adapt_every: 50     # updates between adaptations
adapt_factor: 1.01

# @package noise
kind: gaussian
sigma: 0.2          # std of N(0, sigma^2) in the unit action box

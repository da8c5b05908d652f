# @package noise
kind: ou
sigma: 0.2
ou_theta: 0.15
ou_dt: 0.01
ou_mu: 0.0

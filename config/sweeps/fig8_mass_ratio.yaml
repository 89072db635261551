# The paper's Fig. 8: A_max against the mass ratio mu at Omega = lambda = 1.5 rad/s, for
# the single-stop absorber (omega = 0.75 rad/s, r = 0.6) and the double-stop one
# (omega = 0.75 rad/s, r = 0.6, alpha = 0.05 rad), both from rest. The caption gives no
# range of mu: 0.005-0.2 covers light to heavy pendulums around the paper's 0.04.
#   sweep config/sweeps/fig8_mass_ratio.yaml --out out/fig8
title: "Fig. 8: Ω = 1.5 rad/s, ω = 0.75 rad/s, r = 0.6 (double: α = 0.05 rad)"
base: ../paper_single.yaml
set:
  excitation.frequency: 1.5
  absorber.pendulum_frequency: 0.75
  absorber.restitution: 0.6
  absorber.clearance_angle: 0.05   # used by the double stop only
duration: 300
steady_periods: 20
vary:
  absorber.mass_ratio: {start: 0.005, stop: 0.2, num: 79}   # mu [-], steps of 0.0025
  absorber.type: [single, double]

# The paper's Fig. 9: A_max against the coefficient of restitution r, single stop,
# mu = 0.04, omega = 0.75 rad/s, Omega = lambda = 1.5 rad/s, from rest. (The caption's
# "r = 0.6" is the value of the other figures; here r is what varies.)
#   sweep config/sweeps/fig9_restitution.yaml --out out/fig9
title: "Fig. 9: single stop, μ = 0.04, ω = 0.75 rad/s, Ω = 1.5 rad/s"
base: ../paper_single.yaml
set:
  excitation.frequency: 1.5
  absorber.pendulum_frequency: 0.75
  absorber.mass_ratio: 0.04
duration: 300
steady_periods: 20
vary:
  absorber.restitution: {start: 0.0, stop: 1.0, num: 101}   # r [-]

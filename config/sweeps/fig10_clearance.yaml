# The paper's Fig. 10: A_max against the clearance angle alpha of the double stop
# (Fig. 4b), mu = 0.04, r = 0.6, omega = 0.75 rad/s, Omega = lambda = 1.5 rad/s, from
# rest. The caption gives no range: 0.005-0.3 rad runs from a pendulum that hardly
# moves (alpha -> 0, a rigid extra mass) to one that swings freely between its stops.
#   sweep config/sweeps/fig10_clearance.yaml --out out/fig10
title: "Fig. 10: double stop, μ = 0.04, r = 0.6, ω = 0.75 rad/s, Ω = 1.5 rad/s"
base: ../paper_double.yaml
set:
  excitation.frequency: 1.5
  absorber.pendulum_frequency: 0.75
  absorber.mass_ratio: 0.04
  absorber.restitution: 0.6
duration: 300
steady_periods: 20
vary:
  absorber.clearance_angle: {start: 0.005, stop: 0.3, num: 119}   # alpha [rad], 0.0025 steps

# The classical impact absorber (paper section 3, Fig. 12: a mass in a cavity, c = 1 m
# from the centre to each wall) against the two pendulum absorbers at equal mass ratio
# mu = 0.04 and r = 0.6: A_max against Omega, 0.5-2.5 rad/s. Pendulums: omega = 0.75
# rad/s; double stop alpha = 0.1 rad (Fig. 6).
#   sweep config/sweeps/classical_vs_pendulum.yaml --out out/classical
title: "Classical absorber (c = 1 m) vs pendulums (ω = 0.75 rad/s), μ = 0.04, r = 0.6"
base: ../paper_single.yaml
set:
  absorber.mass_ratio: 0.04
  absorber.restitution: 0.6
  absorber.pendulum_frequency: 0.75   # pendulums only
  absorber.clearance_angle: 0.1       # double stop only
  absorber.gap: 1.0                   # classical only
duration: 300
steady_periods: 20
vary:
  excitation.frequency: {start: 0.5, stop: 2.5, num: 101}   # Omega [rad/s]
  absorber.type: [single, double, classical]

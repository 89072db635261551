# Where our numbers and the paper's may part: Fig. 7's curve for omega = 0.75 rad/s
# (single stop, mu = 0.04, r = 0.6) computed three ways. `exact, event` is the
# default: Lagrange's equations with (m1 + m2) on x, impacts located to round-off and
# persistent contact on the stop. `paper, event` keeps the located impacts but uses
# the paper's eq. (5) with m1 on x. `paper, euler` is the paper's own scheme, eq. (7):
# explicit Euler with a 1 ms step, impacts applied at step granularity.
#   sweep config/sweeps/paper_scheme.yaml --out out/paper_scheme
title: "Fig. 7, ω = 0.75 rad/s: exact vs the paper's equations and Euler scheme"
base: ../paper_single.yaml
set:
  absorber.pendulum_frequency: 0.75
  absorber.mass_ratio: 0.04
  absorber.restitution: 0.6
  model.euler_step: 1.0e-3  # euler only [s]
duration: 300
steady_periods: 20
vary:
  excitation.frequency: {start: 0.5, stop: 2.5, num: 101}   # Omega [rad/s]
sets:
  - {model.formulation: exact, model.integrator: event}
  - {model.formulation: paper, model.integrator: event}
  - {model.formulation: paper, model.integrator: euler}

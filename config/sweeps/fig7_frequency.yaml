# The paper's Fig. 7: the largest displacement A_max of the main mass (transient
# included) against the excitation frequency Omega, 0.5-2.5 rad/s, for five pendulum
# frequencies omega; single stop, mu = 0.04, r = 0.6 (the caption), lambda = 1.5 rad/s,
# b = 0.1 1/s, p0 = 0.5 N/kg, from rest. The caption does not give the five omega: these
# bracket omega = lambda/2 = 0.75 rad/s, where the one-sided pendulum (which swings at
# about 2 omega) is tuned to the structure, up to omega = lambda.
#   sweep config/sweeps/fig7_frequency.yaml --out out/fig7
title: "Fig. 7: single stop, μ = 0.04, r = 0.6"
base: ../paper_single.yaml
set:
  absorber.mass_ratio: 0.04
  absorber.restitution: 0.6
  # model.rtol stays at the engine's default, 1e-9: a_max is then within 1e-7 relative
  # of a run at 1e-11 (README, "Sweeps and the paper's figures").
duration: 300          # s per run
steady_periods: 20     # a_ss, impacts_per_period: the last 20 excitation periods
vary:
  excitation.frequency: {start: 0.5, stop: 2.5, num: 201}   # Omega [rad/s]
  absorber.pendulum_frequency: [0.5, 0.625, 0.75, 1.0, 1.5]  # omega [rad/s]

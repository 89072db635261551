# The paper's single-stop absorber (Fig. 5 parameters) designed for a frequency band:
# which pendulum frequency omega and mass ratio mu keep the structure's worst steady
# amplitude over Omega in [1.3, 1.7] rad/s lowest, while no impact in any of those load
# cases is faster than 6 m/s? The paper's own design (omega = 0.75, mu = 0.04) is the
# base and starts in the population.
#
#   optimize config/designs/paper_single_speed_limit.yaml --out out/design
#   optimize config/designs/paper_single_speed_limit.yaml --out out/design --front 4:11:8
#
# docs/optimize.md says what it finds.
base: ../paper_single.yaml
title: Single stop, Omega in [1.3, 1.7], impact speed <= 6 m/s
duration: 300
steady_periods: 20
vary:
  absorber.pendulum_frequency: [0.4, 1.6]
  absorber.mass_ratio: [0.02, 0.10]
over:
  excitation.frequency: {start: 1.3, stop: 1.7, num: 21}
minimize: {metric: a_ss, reduce: max}
constraints:
  impact_speed_max: {max: 6.0, reduce: max}
seed: 1
budget: 2000

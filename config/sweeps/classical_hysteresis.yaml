# The classical absorber at c = 1 (config/paper_classical.yaml) stepped up and back down
# in the excitation frequency: each point starts where the last one ended, so the two
# branches show the coexisting motions and their jumps (docs/sweeps.md, Continuation).
base: ../paper_classical.yaml
title: classical absorber, c = 1 m, up and down
continuation: both
settle_periods: 200
steady_periods: 20
vary:
  excitation.frequency: {start: 1.0, stop: 2.0, num: 51}

"""
The integrator's arrays: the state vector, the workspace and the status codes.

The compiled drivers take plain float arrays and update them in place, so that a call
can return at any step boundary and the next call goes on where it stopped:

* ``y``, shape (NY,): the state per unit main mass, x [m], dx/dt [m/s], s [rad or m],
  ds/dt [rad/s or m/s], and two energy integrals riding along, the input work and the
  damping loss [J/kg];
* ``W``, shape (W_SIZE,): the workspace, everything else that persists between calls
  (time, step size, the contact mode, the stop just left, counters, the accumulators of
  the run's extrema and of the steady window, the state of the Euler scheme).

The simulator (core/simulator.py) owns these arrays; nothing outside core/ reads them,
and the rows the drivers write into the sample and event buffers are defined by
core/records.py.
"""

from __future__ import annotations

import numpy as np

NY = 6          # x, xd, s, sd, work_in, loss_damping
NERR = 4        # components under error control: the mechanical state
Y_X, Y_XD, Y_S, Y_SD, Y_WORK, Y_DAMP = 0, 1, 2, 3, 4, 5

# Workspace W: the integrator's persistent state between calls.
W_T = 0             # current time [s]
W_H = 1             # proposed step [s]
W_MODE = 2          # -1 free flight, j >= 0 resting on stop j (persistent contact)
W_DEP_STOP = 3      # stop the absorber has just left (-1: none)
W_DEP_ORDER = 4     # k in g / theta^k for that stop during the next step
W_THETA = 5         # excitation phase at W_T [rad], kept in [0, 2 pi)
W_FSAL = 6          # 1 when K[0] holds f at the current state
W_NEXT_SAMPLE = 7   # index k of the next sample time k / W_SAMPLE_RATE
W_SAMPLE_RATE = 8   # samples per simulated second (0: none)
W_STEPS = 9         # accepted steps
W_REJECTED = 10     # rejected steps
W_RHS = 11          # right-hand side evaluations
W_SAME_TIME = 12    # events at the current instant, to stop a runaway cascade
W_LAST_EVENT_T = 13
W_IMPACTS = 14      # impacts since the accumulators were reset
W_LOSS_IMPACT = 15  # impact loss per unit mass [J/kg], cumulative
W_XABS_MAX = 16     # max |x| since the accumulators were reset [m]
W_WIN_START = 17    # start of the steady window [s] (inf: no window)
W_WIN_ACTIVE = 18
W_WIN_XMIN = 19
W_WIN_XMAX = 20
W_WIN_IMPACTS = 21
W_WIN_DAMP = 23     # damping loss and impact loss at the window start
W_WIN_IMP = 24
W_VIMP_MAX = 25     # largest contact-point speed before an impact [m/s]
W_CONTACTS = 26     # contact phases entered
W_EULER_XDD = 27    # euler: accelerations lagged by one step, as in the paper's eq. (7)
W_EULER_SDD = 28
W_EULER_N = 29      # euler: steps taken since W_EULER_T0
W_EULER_T0 = 30
W_EULER_PREV = 31   # euler: the state at the previous grid point (NY values)
W_ERR_OLD = 37      # error norm of the last accepted step, for the PI controller
W_FIXED_H = 38      # > 0: take steps of exactly this size, without error control (tests)
W_YMAX = 39         # largest |y_i| so far of the NERR controlled components: the error scale
W_LAST_IMPACT_T = 43     # time and stop of the last impact, to recognise a rattle
W_LAST_IMPACT_STOP = 44
W_SIZE = 45

# Status codes returned by the drivers: >= 0 to be called again, < 0 a failure.
DONE = 0
SAMPLES_FULL = 1
EVENTS_FULL = 2
FAIL_NONFINITE = -1
FAIL_STEP_UNDERFLOW = -2
FAIL_EVENT_CASCADE = -3


def new_workspace(sample_rate: float) -> np.ndarray:
    """Return a fresh workspace for a run starting at t = 0."""
    W = np.zeros(W_SIZE)
    W[W_MODE] = -1.0
    W[W_DEP_STOP] = -1.0
    W[W_LAST_IMPACT_STOP] = -1.0
    W[W_SAMPLE_RATE] = sample_rate
    W[W_LAST_EVENT_T] = -np.inf
    W[W_WIN_START] = np.inf
    return W

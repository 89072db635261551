"""
The integrator's arrays: the state vector, the workspace and the status codes.

The compiled drivers take plain float arrays and update them in place, so that a call
can return at any step boundary and the next call goes on where it stopped:

* ``y``, shape (NY,): the state per unit main mass, x [m], dx/dt [m/s], s [rad or m],
  ds/dt [rad/s or m/s], and integrals riding along: the input work and the damping
  loss [J/kg], and for a compliant contact the energy it dissipated [J/kg] and its
  impulse at the contact point [N s/kg] (zero with rigid stops);
* ``W``, shape (W_SIZE,): the workspace, everything else that persists between calls
  (time, step size, the contact mode, the stop just left, counters, the accumulators of
  the run's extrema and of the steady window, the state of the Euler scheme, the
  compliant contact under way).

The simulator (core/simulator.py) owns these arrays; nothing outside core/ reads them,
and the rows the drivers write into the sample and event buffers are defined by
core/records.py.
"""

from __future__ import annotations

import numpy as np

NY = 8          # x, xd, s, sd, work_in, loss_damping, loss_contact, contact impulse
NERR = 4        # components under error control: the mechanical state
Y_X, Y_XD, Y_S, Y_SD, Y_WORK, Y_DAMP = 0, 1, 2, 3, 4, 5
Y_CLOSS = 6     # energy dissipated in compliant contacts since the start [J/kg]
Y_CIMP = 7      # impulse of the compliant contact under way at its point [N s/kg]

# Contact modes in W[W_MODE]: MODE_FREE in flight; j (0 <= j < MODE_COMPLIANT) resting
# on stop j (persistent contact, the absorber held on the stop); MODE_COMPLIANT + j in a
# compliant contact with stop j (the absorber inside it, pushed out by the contact force).
MODE_FREE = -1
MODE_COMPLIANT = 16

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
W_WIN_CLOSS = 22    # compliant contact loss y[Y_CLOSS] at the window start
W_WIN_DAMP = 23     # damping loss and impact loss at the window start
W_WIN_IMP = 24
W_VIMP_MAX = 25     # largest contact-point speed before an impact [m/s]
W_CONTACTS = 26     # contact phases entered
W_EULER_XDD = 27    # euler: accelerations lagged by one step, as in the paper's eq. (7)
W_EULER_SDD = 28
W_EULER_N = 29      # euler: steps taken since W_EULER_T0
W_EULER_T0 = 30
W_EULER_PREV = 31   # euler: the state at the previous grid point (NY values)
W_ERR_OLD = 39      # error norm of the last accepted step, for the PI controller
W_FIXED_H = 40      # > 0: take steps of exactly this size, without error control (tests)
W_YMAX = 41         # largest |y_i| so far of the NERR controlled components: the error scale
W_LAST_IMPACT_T = 45     # time and stop of the last impact, to recognise a rattle
W_LAST_IMPACT_STOP = 46
# The compliant contact under way (contact.py), from its onset to its end.
W_PEN_STOP = 47     # in flight but still inside this stop, after its force let go (-1: none)
W_C_T0 = 48         # onset time [s]
W_C_VREF = 49       # hunt_crossley's v_ref: max(approach speed, P_CV_FLOOR) [m/s]
W_C_FMAX = 50       # peak force so far, per unit m1 [N/kg]
W_C_DMAX = 51       # maximum penetration so far [m]
W_C_LOSS0 = 52      # y[Y_CLOSS] at the onset
W_C_X = 53          # x, dx/dt, ds/dt and the gap residual at the onset
W_C_XD_B = 54
W_C_SD_B = 55
W_C_RESIDUAL = 56
W_C_FRESH = 57      # 1 during the first step of a contact, which starts on the stop
# Run accumulators of compliant contacts, since the accumulators were reset.
W_CF_MAX = 58       # largest peak force, per unit m1 [N/kg]
W_CD_MIN = 59       # shortest duration of a contact that ended in separation [s]
W_PEN_MAX = 60      # largest penetration [m]
W_SIZE = 61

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
    W[W_PEN_STOP] = -1.0
    W[W_CD_MIN] = np.inf
    return W

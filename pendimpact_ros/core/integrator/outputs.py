"""
What the drivers report besides impacts: samples on the time grid and the run's extrema.

* Samples are taken at the times k / rate exactly (rate = W[W_SAMPLE_RATE]), from the
  continuous extension of the step they fall in, and written as rows of the sample
  buffer S as core/records.py defines them (SI units: the integrator's state is per
  unit main mass).
* The accumulators in W follow the run: max |x| since they were reset, and over the
  steady window (the last periods of a run) the extrema of x, the impacts and the
  losses, with the extrema of x located on the extension, between step ends.
"""

from __future__ import annotations

import math

import numpy as np

from pendimpact_ros.core._jit import njit
from pendimpact_ros.core.integrator.dop853 import dense, dense1, NDENSE
from pendimpact_ros.core.integrator.layout import (
    MODE_COMPLIANT, W_C_VREF, W_CD_MIN, W_CF_MAX, W_CONTACTS, W_IMPACTS, W_LOSS_IMPACT, W_MODE,
    W_NEXT_SAMPLE, W_PEN_MAX, W_SAMPLE_RATE, W_T, W_THETA, W_VIMP_MAX, W_WIN_ACTIVE, W_WIN_CLOSS,
    W_WIN_DAMP, W_WIN_IMP, W_WIN_IMPACTS, W_WIN_START, W_WIN_XMAX, W_WIN_XMIN, W_XABS_MAX,
    Y_CLOSS, Y_DAMP, Y_S, Y_SD, Y_WORK, Y_X, Y_XD,
)
from pendimpact_ros.core.integrator.roots import sign_change_root
from pendimpact_ros.core.integrator.vector_field import rhs, TWO_PI
from pendimpact_ros.core.model import (
    applied_force, contact_elastic_energy, contact_force, contact_lever, CONTACT_RIGID,
    kinetic_energy, normal_force, P_CONTACT, P_M1, P_OMEGA, potential_energy,
)
from pendimpact_ros.core.records import (
    S_CONTACT, S_DAMP, S_ENERGY, S_FORCE, S_IMP, S_MODE, S_S, S_SD, S_SDD, S_T, S_THETA, S_WORK,
    S_X, S_XD, S_XDD,
)


@njit
def reset_accumulators(W: np.ndarray, y: np.ndarray, window_start: float) -> None:
    """Start the run accumulators (extrema, counts, steady window) at the present."""
    W[W_IMPACTS] = 0.0
    W[W_XABS_MAX] = abs(y[Y_X])
    W[W_VIMP_MAX] = 0.0
    W[W_CONTACTS] = 1.0 if 0.0 <= W[W_MODE] < MODE_COMPLIANT else 0.0
    W[W_CF_MAX] = 0.0
    W[W_CD_MIN] = np.inf
    W[W_PEN_MAX] = 0.0
    W[W_WIN_START] = window_start
    W[W_WIN_ACTIVE] = 0.0
    W[W_WIN_IMPACTS] = 0.0
    if window_start <= W[W_T]:
        open_window(W, y)


@njit
def open_window(W: np.ndarray, y: np.ndarray) -> None:
    """Open the steady window at the state y: its extrema and losses start here."""
    W[W_WIN_ACTIVE] = 1.0
    W[W_WIN_XMIN] = y[Y_X]
    W[W_WIN_XMAX] = y[Y_X]
    W[W_WIN_DAMP] = y[Y_DAMP]
    W[W_WIN_IMP] = W[W_LOSS_IMPACT]
    W[W_WIN_CLOSS] = y[Y_CLOSS]


@njit
def x_extremum(C: np.ndarray, a: float, b: float) -> float:
    """Return theta of an interior extremum of x on [a, b], or -1 if there is none."""
    fa = 0.0
    fb = 0.0
    for k in range(NDENSE - 1, -1, -1):
        fa = fa * a + (k + 1) * C[k, Y_X]
        fb = fb * b + (k + 1) * C[k, Y_X]
    if (fa > 0.0 and fb < 0.0) or (fa < 0.0 and fb > 0.0):
        c = np.empty(NDENSE)
        for k in range(NDENSE):
            c[k] = (k + 1) * C[k, Y_X]
        return sign_change_root(c, NDENSE - 1, a, b, fa, fb)
    return -1.0


@njit
def track(y: np.ndarray, C: np.ndarray, have_dense: bool, t0: float, h: float,
          th_end: float, x_end: float, W: np.ndarray, ys: np.ndarray) -> None:
    """
    Update the extrema of x and the steady window over theta in [0, th_end].

    Without the extension (``have_dense`` False) the caller has made sure that x has no
    interior extremum and that the window does not open inside the step.
    """
    th_win = 2.0
    if W[W_WIN_ACTIVE] != 0.0:
        th_win = 0.0
    elif have_dense and W[W_WIN_START] <= t0 + th_end * h:
        th_win = max(0.0, (W[W_WIN_START] - t0) / h) if h > 0.0 else 0.0
        th_win = min(th_win, th_end)
        dense(y, C, th_win, ys)
        open_window(W, ys)
    note_x(W, x_end, True)
    if have_dense:
        th = x_extremum(C, 0.0, th_end)
        if th >= 0.0:
            note_x(W, dense1(y, C, th, Y_X), th >= th_win)


@njit
def note_x(W: np.ndarray, x: float, in_window: bool) -> None:
    """Take x [m] into the run's extrema, and into the window's if ``in_window``."""
    if abs(x) > W[W_XABS_MAX]:
        W[W_XABS_MAX] = abs(x)
    if in_window and W[W_WIN_ACTIVE] != 0.0:
        if x < W[W_WIN_XMIN]:
            W[W_WIN_XMIN] = x
        if x > W[W_WIN_XMAX]:
            W[W_WIN_XMAX] = x


@njit
def write_sample(P: np.ndarray, mode: int, t: float, yv: np.ndarray, theta: float,
                 W: np.ndarray, S: np.ndarray, row: int, dy: np.ndarray) -> None:
    """Write row ``row`` of S: the state yv at time t [s] and phase theta, in SI."""
    rhs(P, mode, yv, theta, dy, W[W_C_VREF])
    m1 = P[P_M1]
    S[row, S_T] = t
    S[row, S_X] = yv[Y_X]
    S[row, S_XD] = yv[Y_XD]
    S[row, S_XDD] = dy[Y_XD]
    S[row, S_S] = yv[Y_S]
    S[row, S_SD] = yv[Y_SD]
    S[row, S_SDD] = dy[Y_SD]
    S[row, S_FORCE] = applied_force(P, theta) * m1
    S[row, S_CONTACT] = 0.0
    S[row, S_THETA] = theta - TWO_PI * math.floor(theta / TWO_PI)
    S[row, S_MODE] = mode
    S[row, S_ENERGY] = (kinetic_energy(P, yv[Y_XD], yv[Y_S], yv[Y_SD])
                        + potential_energy(P, yv[Y_X], yv[Y_S])) * m1
    S[row, S_WORK] = yv[Y_WORK] * m1
    S[row, S_DAMP] = yv[Y_DAMP] * m1
    S[row, S_IMP] = W[W_LOSS_IMPACT] * m1
    if mode >= MODE_COMPLIANT:
        # The generalized contact force, as for persistent contact: l_c F.
        j = mode - MODE_COMPLIANT
        S[row, S_MODE] = j
        S[row, S_CONTACT] = (contact_lever(P) * m1
                             * normal_force(P, yv[Y_S], yv[Y_SD], j, W[W_C_VREF]))
        S[row, S_ENERGY] += contact_elastic_energy(P, yv[Y_S], j) * m1
    elif mode >= 0:
        S[row, S_CONTACT] = contact_force(P, yv[Y_X], yv[Y_XD], mode, theta) * m1
    if int(P[P_CONTACT]) != CONTACT_RIGID:
        S[row, S_IMP] = (W[W_LOSS_IMPACT] + yv[Y_CLOSS]) * m1


@njit
def emit_samples(P: np.ndarray, mode: int, y: np.ndarray, C: np.ndarray, t0: float,
                 h: float, t_lim: float, theta0: float, W: np.ndarray, S: np.ndarray,
                 ns: int, ys: np.ndarray, dy: np.ndarray) -> int:
    """Write the samples k / rate <= t_lim that fall in this step; return the count."""
    rate = W[W_SAMPLE_RATE]
    if rate <= 0.0:
        return ns
    om = P[P_OMEGA]
    while ns < S.shape[0]:
        k = W[W_NEXT_SAMPLE]
        tk = k / rate
        if tk > t_lim:
            break
        th = (tk - t0) / h if h > 0.0 else 0.0
        th = min(max(th, 0.0), 1.0)
        dense(y, C, th, ys)
        write_sample(P, mode, tk, ys, theta0 + om * (tk - t0), W, S, ns, dy)
        ns += 1
        W[W_NEXT_SAMPLE] = k + 1.0
    return ns


@njit
def emit_samples_here(P: np.ndarray, y: np.ndarray, W: np.ndarray, S: np.ndarray,
                      ns: int, dy: np.ndarray) -> int:
    """Write the samples due exactly at the current time, when no step is taken."""
    rate = W[W_SAMPLE_RATE]
    if rate <= 0.0:
        return ns
    while ns < S.shape[0] and W[W_NEXT_SAMPLE] / rate <= W[W_T]:
        write_sample(P, int(W[W_MODE]), W[W_NEXT_SAMPLE] / rate, y, W[W_THETA], W, S,
                     ns, dy)
        ns += 1
        W[W_NEXT_SAMPLE] += 1.0
    return ns

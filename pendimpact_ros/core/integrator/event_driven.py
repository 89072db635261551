"""
The compiled inner loop: integration between impacts, impacts, contact phases.

Between events the motion is integrated with the Dormand-Prince 8(5,3) pair (DOP853:
FSAL, an 8th-order solution with error estimates of orders 5 and 3, controlled on the
mechanical state relative to each coordinate's amplitude) and its continuous extension
of order 7, whose three extra stages are computed only for the steps that need it: a
stop within reach, a sample time, an extremum of x. Events are located on that
polynomial:

* impacts: the first root in the step of each gap polynomial g_j(theta) is isolated
  between the critical points of the polynomial (so a graze that dips below zero and
  comes back inside one step is caught) and refined by a safeguarded regula falsi to
  round-off in theta, i.e. far below 1e-12 s;
* a free flight that starts on a stop has g = 0 at its own start. The gap polynomial
  is divided by theta^k there (k = 1 after a bounce, 2 when leaving from rest, 3 when
  a contact phase ends), which removes the root at the start without hiding a return
  inside the same step;
* persistent contact begins when an impact sequence would accumulate (its next bounce
  would be shorter than the shortest flight resolved) or the absorber rests on a stop
  that the free motion presses into; the constrained motion is integrated with
  ds/dt = 0, and the contact ends where its force turns tensile (a root of the force,
  found by bracketing on sample points of the step and regula falsi).

State vector y (per unit main mass): x, dx/dt, s, ds/dt, input work, damping loss.
The kernels return at step boundaries only, when the target time is reached or an
output buffer is full, so a caller can drain the buffers and call again.
"""

from __future__ import annotations

import math

import numpy as np

from pendimpact_ros.core._jit import njit
from pendimpact_ros.core.integrator.dop853 import (
    control_step, dense, dense1, dense_prepare, NDENSE, try_step,
)
from pendimpact_ros.core.integrator.layout import (
    DONE, EVENTS_FULL, FAIL_EVENT_CASCADE, FAIL_NONFINITE, FAIL_STEP_UNDERFLOW, NY, SAMPLES_FULL,
    W_CONTACTS, W_DEP_ORDER, W_DEP_STOP, W_EULER_N, W_EULER_PREV, W_EULER_SDD, W_EULER_T0,
    W_EULER_XDD, W_FIXED_H, W_FSAL, W_H, W_IMPACTS, W_LAST_EVENT_T, W_LAST_IMPACT_STOP,
    W_LAST_IMPACT_T, W_LOSS_IMPACT, W_MODE, W_NEXT_SAMPLE, W_RHS, W_SAME_TIME, W_SAMPLE_RATE,
    W_STEPS, W_T, W_THETA, W_VIMP_MAX, W_WIN_ACTIVE, W_WIN_DAMP, W_WIN_IMP, W_WIN_IMPACTS,
    W_WIN_START, W_WIN_XMAX, W_WIN_XMIN, W_XABS_MAX, Y_DAMP, Y_S, Y_SD, Y_WORK, Y_X, Y_XD,
)
from pendimpact_ros.core.integrator.roots import (
    falsi_point, first_descent_root, illinois, sign_change_root,
)
from pendimpact_ros.core.integrator.vector_field import rhs, TWO_PI, wrap_phase
from pendimpact_ros.core.model import (
    applied_force, contact_force, contact_lever, impact_velocities, KIND_CLASSICAL, KIND_PENDULUM,
    kinetic_energy, normal_accel_free, P_B, P_EULER_DT, P_G, P_KIND, P_L, P_LAM2, P_M1, P_M11,
    P_MU, P_NSTOPS, P_OMEGA, P_R, P_STOP_LABEL, P_STOP_POS, P_STOP_SIGN, potential_energy,
)
from pendimpact_ros.core.records import (
    E_CONTACT, E_ELOST, E_IMPULSE, E_INDEX, E_RESIDUAL, E_S, E_SD_A, E_SD_B, E_STOP, E_T, E_VA,
    E_VB, E_X, E_XD_A, E_XD_B, S_CONTACT, S_DAMP, S_ENERGY, S_FORCE, S_IMP, S_MODE, S_S, S_SD,
    S_SDD, S_T, S_THETA, S_WORK, S_X, S_XD, S_XDD,
)

# The shortest flight the impact model resolves, as a fraction of the system's shortest
# period T = 2 pi / max(lambda, Omega, omega) (see time_scale). A bounce that would be
# shorter, or an impact that follows the previous one sooner, is plastic: the flights
# skipped stay within |a| (MIN_FLIGHT_FRACTION T)^2 / 8 of the stop (1e-11 rad for the
# paper's case). This ends every Zeno accumulation in persistent contact, and bounds the
# work per simulated second whatever r and the clearance are: without it a bouncing
# sequence costs ~ log(1/eps) / (1 - r) impacts, and for r -> 1 a rattle between two stops
# grows like 1 / sqrt(clearance) as the clearance vanishes.
MIN_FLIGHT_FRACTION = 1e-5
# Events at one instant beyond this count mean the model cannot decide what to do.
MAX_EVENTS_AT_ONE_TIME = 64


@njit
def reset_accumulators(W: np.ndarray, y: np.ndarray, window_start: float) -> None:
    """Start the run accumulators (extrema, counts, steady window) at the present."""
    W[W_IMPACTS] = 0.0
    W[W_XABS_MAX] = abs(y[Y_X])
    W[W_VIMP_MAX] = 0.0
    W[W_CONTACTS] = 1.0 if W[W_MODE] >= 0.0 else 0.0
    W[W_WIN_START] = window_start
    W[W_WIN_ACTIVE] = 0.0
    W[W_WIN_IMPACTS] = 0.0
    if window_start <= W[W_T]:
        _open_window(W, y)


@njit
def _open_window(W: np.ndarray, y: np.ndarray) -> None:
    W[W_WIN_ACTIVE] = 1.0
    W[W_WIN_XMIN] = y[Y_X]
    W[W_WIN_XMAX] = y[Y_X]
    W[W_WIN_DAMP] = y[Y_DAMP]
    W[W_WIN_IMP] = W[W_LOSS_IMPACT]


@njit
def time_scale(P: np.ndarray) -> float:
    """Shortest period of the system, 2 pi / max(lambda, Omega, omega) [s]."""
    fastest = max(math.sqrt(P[P_LAM2]), P[P_OMEGA])
    if int(P[P_KIND]) == KIND_PENDULUM:
        fastest = max(fastest, math.sqrt(P[P_G] / P[P_L]))
    return float(TWO_PI / fastest)


@njit
def gap(P: np.ndarray, s: float, j: int) -> float:
    """Gap g_j = sigma_j (s - b_j) of stop j [rad or m]."""
    return float(P[P_STOP_SIGN + 2 * j] * (s - P[P_STOP_POS + 2 * j]))


@njit
def init_mode(P: np.ndarray, y: np.ndarray, W: np.ndarray) -> None:
    """Decide whether the run starts in flight, leaving a stop, or resting on it."""
    W[W_MODE] = -1.0
    W[W_DEP_STOP] = -1.0
    W[W_FSAL] = 0.0
    for j in range(int(P[P_NSTOPS])):
        if gap(P, y[Y_S], j) != 0.0:
            continue
        vn = P[P_STOP_SIGN + 2 * j] * y[Y_SD]
        if vn > 0.0:
            W[W_DEP_STOP] = j
            W[W_DEP_ORDER] = 1.0
        elif vn == 0.0:
            an = normal_accel_free(P, y[Y_X], y[Y_XD], y[Y_S], 0.0, j, W[W_THETA])
            if an <= 0.0:
                # Pressed onto the stop, or balanced on it (the paper's start at rest,
                # where the force then grows and presses): contact, whose force is
                # watched from here on.
                W[W_MODE] = j
            else:
                W[W_DEP_STOP] = j
                W[W_DEP_ORDER] = 2.0
        # vn < 0: moving into the stop at t0; the first step finds the impact at t0.


@njit
def _stops_out_of_reach(P: np.ndarray, y: np.ndarray, y1: np.ndarray, K: np.ndarray,
                        h: float, W: np.ndarray) -> bool:
    """
    Return True when no stop can be reached within the step, without the extension.

    |s(t) - s(t0)| <= h max |ds/dt|, and the stage derivatives sample ds/dt across the
    step; the margin covers the growth of ds/dt between sample points. Most steps of a
    swing pass this test and never pay for the extension's three extra stages.
    """
    n = int(P[P_NSTOPS])
    if n == 0:
        return True
    dep = int(W[W_DEP_STOP])
    if dep >= 0:
        return False
    vmax = 0.0
    amax = 0.0
    for j in range(13):
        vmax = max(vmax, abs(K[j, Y_S]))
        amax = max(amax, abs(K[j, Y_SD]))
    reach = 1.25 * h * (vmax + 0.25 * h * amax)
    for j in range(n):
        if min(gap(P, y[Y_S], j), gap(P, y1[Y_S], j)) <= reach:
            return False
    return True


# -- events within an accepted step -------------------------------------------------


@njit
def _first_impact(P: np.ndarray, y: np.ndarray, C: np.ndarray, W: np.ndarray,
                  gc: np.ndarray) -> tuple[float, int]:
    """Earliest theta in [0, 1] at which a gap closes, and the stop; (-1, -1) if none."""
    best = -1.0
    best_j = -1
    dep = int(W[W_DEP_STOP])
    for j in range(int(P[P_NSTOPS])):
        sign = P[P_STOP_SIGN + 2 * j]
        gc[0] = gap(P, y[Y_S], j)
        for i in range(NDENSE):
            gc[i + 1] = sign * C[i, Y_S]
        n = NDENSE
        if j == dep:
            # Leaving this stop: g = 0 at theta = 0 by construction. Divide by theta^k
            # so that the root at the start disappears; if the leading coefficient
            # left is not positive (the departure is within round-off), divide once
            # more rather than report the start itself as a return.
            k = int(W[W_DEP_ORDER])
            while k <= NDENSE and gc[k] <= 0.0:
                k += 1
            if k > NDENSE:
                continue
            for i in range(n - k + 1):
                gc[i] = gc[i + k]
            n -= k
        th = first_descent_root(gc, n)
        if th >= 0.0 and (best < 0.0 or th < best):
            best = th
            best_j = j
    return best, best_j


@njit
def _liftoff(P: np.ndarray, y: np.ndarray, C: np.ndarray, h: float, theta0: float,
             j: int, ys: np.ndarray) -> float:
    """
    First theta in [0, 1] where the contact force of stop j turns tensile; -1: none.

    The force is smooth but not a polynomial in theta (it holds sin theta of the
    excitation), so it is bracketed on five points of the step and refined by
    regula falsi on the continuous extension.
    """
    om = P[P_OMEGA]
    fa = contact_force(P, y[Y_X], y[Y_XD], j, theta0)
    if fa < 0.0:
        return 0.0
    a = 0.0
    for k in range(1, 5):
        b = 0.25 * k
        dense(y, C, b, ys)
        fb = contact_force(P, ys[Y_X], ys[Y_XD], j, theta0 + om * b * h)
        if fb < 0.0:
            if fa == 0.0:
                return a
            side = 0
            for _ in range(200):
                if b - a <= 2e-16:
                    break
                x = falsi_point(a, b, fa, fb)
                dense(y, C, x, ys)
                fx = contact_force(P, ys[Y_X], ys[Y_XD], j, theta0 + om * x * h)
                a, fa, b, fb, side = illinois(a, fa, b, fb, x, fx, fx >= 0.0, side)
            return b
        a, fa = b, fb
    return -1.0


@njit
def _x_extremum(C: np.ndarray, a: float, b: float) -> float:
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
def _track(y: np.ndarray, C: np.ndarray, have_dense: bool, t0: float, h: float,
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
        _open_window(W, ys)
    _note_x(W, x_end, True)
    if have_dense:
        th = _x_extremum(C, 0.0, th_end)
        if th >= 0.0:
            _note_x(W, dense1(y, C, th, Y_X), th >= th_win)


@njit
def _note_x(W: np.ndarray, x: float, in_window: bool) -> None:
    if abs(x) > W[W_XABS_MAX]:
        W[W_XABS_MAX] = abs(x)
    if in_window and W[W_WIN_ACTIVE] != 0.0:
        if x < W[W_WIN_XMIN]:
            W[W_WIN_XMIN] = x
        if x > W[W_WIN_XMAX]:
            W[W_WIN_XMAX] = x


@njit
def _write_sample(P: np.ndarray, mode: int, t: float, yv: np.ndarray, theta: float,
                  W: np.ndarray, S: np.ndarray, row: int, dy: np.ndarray) -> None:
    rhs(P, mode, yv, theta, dy)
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
    if mode >= 0:
        S[row, S_CONTACT] = contact_force(P, yv[Y_X], yv[Y_XD], mode, theta) * m1
    S[row, S_THETA] = theta - TWO_PI * math.floor(theta / TWO_PI)
    S[row, S_MODE] = mode
    S[row, S_ENERGY] = (kinetic_energy(P, yv[Y_XD], yv[Y_S], yv[Y_SD])
                        + potential_energy(P, yv[Y_X], yv[Y_S])) * m1
    S[row, S_WORK] = yv[Y_WORK] * m1
    S[row, S_DAMP] = yv[Y_DAMP] * m1
    S[row, S_IMP] = W[W_LOSS_IMPACT] * m1


@njit
def _emit_samples(P: np.ndarray, mode: int, y: np.ndarray, C: np.ndarray, t0: float,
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
        _write_sample(P, mode, tk, ys, theta0 + om * (tk - t0), W, S, ns, dy)
        ns += 1
        W[W_NEXT_SAMPLE] = k + 1.0
    return ns


@njit
def _emit_samples_here(P: np.ndarray, y: np.ndarray, W: np.ndarray, S: np.ndarray,
                       ns: int, dy: np.ndarray) -> int:
    # Samples due exactly at the current time when no step is taken (t_end == t).
    rate = W[W_SAMPLE_RATE]
    if rate <= 0.0:
        return ns
    while ns < S.shape[0] and W[W_NEXT_SAMPLE] / rate <= W[W_T]:
        _write_sample(P, int(W[W_MODE]), W[W_NEXT_SAMPLE] / rate, y, W[W_THETA], W, S,
                      ns, dy)
        ns += 1
        W[W_NEXT_SAMPLE] += 1.0
    return ns


@njit
def _impact(P: np.ndarray, y: np.ndarray, j: int, residual: float, t: float,
            theta: float, W: np.ndarray, E: np.ndarray, ne: int) -> int:
    """Apply the impact or touch at stop j to y; write its event; return the count."""
    sign = P[P_STOP_SIGN + 2 * j]
    pos = P[P_STOP_POS + 2 * j]
    y[Y_S] = pos          # on the stop exactly: the root is known to round-off
    vn = sign * y[Y_SD]
    W[W_DEP_STOP] = -1.0
    W[W_MODE] = -1.0
    r = P[P_R]
    if vn >= 0.0:
        # A touch without approach (a graze at zero speed, or a crossing within
        # round-off while moving away): no impulse. Rest or leave.
        an = normal_accel_free(P, y[Y_X], y[Y_XD], pos, y[Y_SD], j, theta)
        if vn == 0.0 and an < 0.0:
            W[W_MODE] = j
            W[W_CONTACTS] += 1.0
        else:
            W[W_DEP_STOP] = j
            W[W_DEP_ORDER] = 1.0 if vn > 0.0 else 2.0
        return ne
    t_before = kinetic_energy(P, y[Y_XD], pos, y[Y_SD])
    xd_b = y[Y_XD]
    sd_b = y[Y_SD]
    min_flight = MIN_FLIGHT_FRACTION * time_scale(P)
    if W[W_LAST_IMPACT_STOP] >= 0.0 and t - W[W_LAST_IMPACT_T] < min_flight:
        r = 0.0       # the flight that ends here was too short to resolve
    W[W_LAST_IMPACT_T] = t
    W[W_LAST_IMPACT_STOP] = j
    xd_a, sd_a, impulse = impact_velocities(P, xd_b, pos, sd_b, j, r)
    vn_a = -r * vn
    an = normal_accel_free(P, y[Y_X], xd_a, pos, sd_a, j, theta)
    contact = False
    if an < 0.0 and (vn_a <= 0.0 or 2.0 * vn_a <= -an * min_flight):
        # Pressed onto the stop, the next bounce would be too short to resolve: end the
        # accumulation with a plastic impact (the remaining bounces would dissipate
        # exactly this normal kinetic energy) and rest on the stop.
        xd_a, sd_a, impulse = impact_velocities(P, xd_b, pos, sd_b, j, 0.0)
        sd_a = 0.0
        vn_a = 0.0
        contact = True
    y[Y_XD] = xd_a
    y[Y_SD] = sd_a
    if contact:
        W[W_MODE] = j
        W[W_CONTACTS] += 1.0
    else:
        W[W_DEP_STOP] = j
        W[W_DEP_ORDER] = 1.0 if vn_a > 0.0 else 2.0
    lost = t_before - kinetic_energy(P, xd_a, pos, sd_a)
    W[W_LOSS_IMPACT] += lost
    m1 = P[P_M1]
    lever = contact_lever(P)
    speed = -vn * lever
    W[W_IMPACTS] += 1.0
    if speed > W[W_VIMP_MAX]:
        W[W_VIMP_MAX] = speed
    if W[W_WIN_ACTIVE] != 0.0:
        W[W_WIN_IMPACTS] += 1.0
    if ne < E.shape[0]:
        E[ne, E_T] = t
        E[ne, E_STOP] = P[P_STOP_LABEL + j]
        E[ne, E_VB] = vn * lever
        E[ne, E_VA] = vn_a * lever
        E[ne, E_IMPULSE] = impulse * m1 / lever
        E[ne, E_ELOST] = lost * m1
        E[ne, E_X] = y[Y_X]
        E[ne, E_S] = pos
        E[ne, E_RESIDUAL] = residual
        E[ne, E_CONTACT] = 1.0 if contact else 0.0
        E[ne, E_INDEX] = j
        E[ne, E_XD_B] = xd_b
        E[ne, E_XD_A] = xd_a
        E[ne, E_SD_B] = sd_b
        E[ne, E_SD_A] = sd_a
        ne += 1
    return ne


@njit
def advance_event(P: np.ndarray, y: np.ndarray, K: np.ndarray, W: np.ndarray,
                  t_end: float, S: np.ndarray, E: np.ndarray) -> tuple[int, int, int]:
    """
    Integrate with the event-driven method from W[W_T] to t_end.

    Parameters
    ----------
    P : ndarray, shape (P_SIZE,)
        Packed constants (``model.pack``).
    y : ndarray, shape (6,)
        State, updated in place.
    K : ndarray, shape (NK, 6)
        Stage derivatives; K[0] is reused between steps (FSAL) while W[W_FSAL] is 1.
    W : ndarray, shape (W_SIZE,)
        Workspace, updated in place.
    t_end : float
        Time to reach [s].
    S, E : ndarray, shape (n, NS) and (m, NE)
        Buffers for samples and impact events.

    Returns
    -------
    status, n_samples, n_events
        ``DONE`` when t_end is reached; ``SAMPLES_FULL`` / ``EVENTS_FULL`` to be called
        again after draining; a negative ``FAIL_*`` code when the run cannot go on.

    """
    ns = 0
    ne = 0
    ys = np.empty(NY)
    y1 = np.empty(NY)
    dy = np.empty(NY)
    C = np.empty((NDENSE, NY))
    gc = np.empty(NDENSE + 1)
    om = P[P_OMEGA]
    rate = W[W_SAMPLE_RATE]
    if W[W_H] <= 0.0:
        # A first step a small fraction of the fastest period; the controller grows it.
        W[W_H] = 1e-3 / max(om, 1.0, math.sqrt(P[P_LAM2]))
    # Within round-off of t_end counts as there: a step of that size would underflow.
    t_close = 4e-16 * max(1.0, abs(t_end))
    while True:
        t0 = W[W_T]
        if t0 >= t_end - t_close:
            if t0 < t_end:
                W[W_T] = t_end
            break
        if ne >= E.shape[0]:
            return EVENTS_FULL, ns, ne
        fixed = W[W_FIXED_H] > 0.0
        h = W[W_FIXED_H] if fixed else W[W_H]
        truncated = False
        if t0 + h >= t_end:
            h = t_end - t0
            truncated = True
        if rate > 0.0:
            room = S.shape[0] - ns
            if room < 2:
                return SAMPLES_FULL, ns, ne
            # At most room - 1 sample times may fall inside the step.
            h_room = (room - 1) / rate
            if h > h_room:
                h = h_room
                truncated = True
                if t_end - (t0 + h) <= t_close:
                    h = t_end - t0
        if h <= 1e-15 * max(1.0, abs(t0)):
            return FAIL_STEP_UNDERFLOW, ns, ne
        mode = int(W[W_MODE])
        theta0 = W[W_THETA]
        err = try_step(P, mode, y, theta0, h, K, W, ys, y1)
        if not math.isfinite(err) or not (math.isfinite(y1[Y_X]) and math.isfinite(y1[Y_S])):
            if not math.isfinite(y[Y_X]):
                return FAIL_NONFINITE, ns, ne
            # A non-finite trial is treated as a very bad step: shrink hard.
            err = 1e10
        if fixed:
            err = 0.0
        if not control_step(W, h, err, truncated, y1):
            continue
        # The extension costs three more evaluations: build it only when the step
        # needs it (a stop within reach, a contact force to watch, a sample time, an
        # extremum of x, the start of the steady window).
        have_dense = False
        th_ev = -1.0
        j_ev = -1
        if mode < 0:
            if not _stops_out_of_reach(P, y, y1, K, h, W):
                dense_prepare(P, mode, y, y1, K, h, theta0, W, ys, C)
                have_dense = True
                th_ev, j_ev = _first_impact(P, y, C, W, gc)
        else:
            dense_prepare(P, mode, y, y1, K, h, theta0, W, ys, C)
            have_dense = True
            th_ev = _liftoff(P, y, C, h, theta0, mode, ys)
            j_ev = mode
        t1 = t_end if (truncated and t0 + h >= t_end - t_close) else t0 + h
        if th_ev < 0.0:
            if not have_dense and (
                    (rate > 0.0 and W[W_NEXT_SAMPLE] / rate <= t1)
                    or (y[Y_XD] > 0.0) != (y1[Y_XD] > 0.0)
                    or (W[W_WIN_ACTIVE] == 0.0 and W[W_WIN_START] <= t1)):
                dense_prepare(P, mode, y, y1, K, h, theta0, W, ys, C)
                have_dense = True
            if have_dense:
                ns = _emit_samples(P, mode, y, C, t0, h, t1, theta0, W, S, ns, ys, dy)
            _track(y, C, have_dense, t0, h, 1.0, y1[Y_X], W, ys)
            for i in range(NY):
                y[i] = y1[i]
            for i in range(NY):
                K[0, i] = K[12, i]
            W[W_T] = t1
            W[W_THETA] = wrap_phase(theta0 + om * h)
            W[W_DEP_STOP] = -1.0
            continue
        # An event at theta th_ev: finish the step there.
        t_ev = t0 + th_ev * h
        ns = _emit_samples(P, mode, y, C, t0, h, t_ev, theta0, W, S, ns, ys, dy)
        _track(y, C, True, t0, h, th_ev, dense1(y, C, th_ev, Y_X), W, ys)
        dense(y, C, th_ev, ys)
        residual = gap(P, ys[Y_S], j_ev) if mode < 0 else 0.0
        for i in range(NY):
            y[i] = ys[i]
        theta_ev = theta0 + om * th_ev * h
        W[W_T] = t_ev
        W[W_THETA] = wrap_phase(theta_ev)
        W[W_FSAL] = 0.0
        if t_ev - W[W_LAST_EVENT_T] <= 1e-13 * max(1.0, abs(t_ev)):
            W[W_SAME_TIME] += 1.0
            if W[W_SAME_TIME] > MAX_EVENTS_AT_ONE_TIME:
                return FAIL_EVENT_CASCADE, ns, ne
        else:
            W[W_SAME_TIME] = 0.0
        W[W_LAST_EVENT_T] = t_ev
        if mode < 0:
            ne = _impact(P, y, j_ev, residual, t_ev, theta_ev, W, E, ne)
        else:
            # The contact force turned tensile: leave the stop with g = g' = g'' = 0.
            y[Y_S] = P[P_STOP_POS + 2 * j_ev]
            y[Y_SD] = 0.0
            W[W_MODE] = -1.0
            W[W_DEP_STOP] = j_ev
            W[W_DEP_ORDER] = 3.0
        if not (math.isfinite(y[Y_X]) and math.isfinite(y[Y_XD])):
            return FAIL_NONFINITE, ns, ne
    ns = _emit_samples_here(P, y, W, S, ns, dy)
    return DONE, ns, ne


# -- the paper's explicit Euler scheme ----------------------------------------------


@njit
def _euler_accels(P: np.ndarray, y: np.ndarray, theta: float, xdd_prev: float,
                  sdd_prev: float) -> tuple[float, float]:
    # Eq. (7): each acceleration is computed from the previous step's state and the
    # other coordinate's previous acceleration, which decouples the mass matrix
    # explicitly instead of inverting it.
    x = y[Y_X]
    xd = y[Y_XD]
    s = y[Y_S]
    sd = y[Y_SD]
    q1 = -P[P_LAM2] * x - P[P_B] * xd + applied_force(P, theta)
    kind = int(P[P_KIND])
    if kind == KIND_PENDULUM:
        mu = P[P_MU]
        l_ = P[P_L]
        q1 += mu * l_ * sd * sd * math.sin(s)
        xdd = (q1 - mu * l_ * math.cos(s) * sdd_prev) / P[P_M11]
        sdd = (-P[P_G] * math.sin(s) - math.cos(s) * xdd_prev) / l_
        return xdd, sdd
    if kind == KIND_CLASSICAL:
        return (q1 - P[P_MU] * sdd_prev) / P[P_M11], -xdd_prev
    return q1, 0.0


@njit
def _euler_samples(P: np.ndarray, y: np.ndarray, W: np.ndarray, t_lim: float,
                   S: np.ndarray, ns: int, ys: np.ndarray, dy: np.ndarray) -> int:
    # Samples in (t_prev, t_lim], interpolated linearly between the grid points.
    rate = W[W_SAMPLE_RATE]
    if rate <= 0.0:
        return ns
    dt = P[P_EULER_DT]
    n = W[W_EULER_N]
    t_cur = W[W_EULER_T0] + n * dt
    om = P[P_OMEGA]
    while ns < S.shape[0]:
        tk = W[W_NEXT_SAMPLE] / rate
        if tk > t_lim:
            break
        a = 1.0 if n == 0.0 else min(max(1.0 - (t_cur - tk) / dt, 0.0), 1.0)
        for i in range(NY):
            prev = W[W_EULER_PREV + i] if n > 0.0 else y[i]
            ys[i] = prev + a * (y[i] - prev)
        _write_sample(P, -1, tk, ys, W[W_THETA] + om * (tk - t_cur), W, S, ns, dy)
        S[ns, S_XDD] = W[W_EULER_XDD]
        S[ns, S_SDD] = W[W_EULER_SDD]
        ns += 1
        W[W_NEXT_SAMPLE] += 1.0
    return ns


@njit
def advance_euler(P: np.ndarray, y: np.ndarray, W: np.ndarray, t_end: float,
                  S: np.ndarray, E: np.ndarray) -> tuple[int, int, int]:
    """
    Integrate with the paper's explicit Euler scheme (eq. (7)) up to t_end.

    The state lives on the grid t_n = W_EULER_T0 + n dt, which may run up to one step
    ahead of t_end; samples at k / rate <= t_end are interpolated linearly between grid
    points. A stop crossed during a step is an impact at the end of that step (the
    paper's granularity): the velocities follow Newton's law and the coordinate is put
    back onto the stop. Same outputs and status codes as :func:`advance_event`.
    """
    ns = 0
    ne = 0
    dt = P[P_EULER_DT]
    om = P[P_OMEGA]
    ys = np.empty(NY)
    dy = np.empty(NY)
    r = P[P_R]
    m1 = P[P_M1]
    lever = contact_lever(P)
    while True:
        t_cur = W[W_EULER_T0] + W[W_EULER_N] * dt
        ns = _euler_samples(P, y, W, min(t_cur, t_end), S, ns, ys, dy)
        if ns >= S.shape[0]:
            return SAMPLES_FULL, ns, ne
        if t_cur >= t_end:
            break
        if ne >= E.shape[0]:
            return EVENTS_FULL, ns, ne
        theta0 = W[W_THETA]
        for i in range(NY):
            W[W_EULER_PREV + i] = y[i]
        x0, xd0, s0, sd0 = y[Y_X], y[Y_XD], y[Y_S], y[Y_SD]
        xdd = W[W_EULER_XDD]
        sdd = W[W_EULER_SDD]
        xdd_new, sdd_new = _euler_accels(P, y, theta0, xdd, sdd)
        y[Y_WORK] += applied_force(P, theta0) * xd0 * dt
        y[Y_DAMP] += P[P_B] * xd0 * xd0 * dt
        y[Y_X] = x0 + xd0 * dt
        y[Y_S] = s0 + sd0 * dt
        y[Y_XD] = xd0 + xdd * dt
        y[Y_SD] = sd0 + sdd * dt
        W[W_EULER_XDD] = xdd_new
        W[W_EULER_SDD] = sdd_new
        W[W_EULER_N] += 1.0
        W[W_STEPS] += 1.0
        W[W_RHS] += 1.0
        t1 = W[W_EULER_T0] + W[W_EULER_N] * dt
        W[W_THETA] = wrap_phase(theta0 + om * dt)
        W[W_T] = t1
        for j in range(int(P[P_NSTOPS])):
            g = gap(P, y[Y_S], j)
            if g >= 0.0:
                continue
            sign = P[P_STOP_SIGN + 2 * j]
            pos = P[P_STOP_POS + 2 * j]
            vn = sign * y[Y_SD]
            y[Y_S] = pos
            if vn >= 0.0:
                continue
            t_before = kinetic_energy(P, y[Y_XD], pos, y[Y_SD])
            xd_a, sd_a, impulse = impact_velocities(P, y[Y_XD], pos, y[Y_SD], j, r)
            lost = t_before - kinetic_energy(P, xd_a, pos, sd_a)
            W[W_LOSS_IMPACT] += lost
            W[W_IMPACTS] += 1.0
            speed = -vn * lever
            if speed > W[W_VIMP_MAX]:
                W[W_VIMP_MAX] = speed
            if W[W_WIN_ACTIVE] != 0.0:
                W[W_WIN_IMPACTS] += 1.0
            E[ne, E_T] = t1
            E[ne, E_STOP] = P[P_STOP_LABEL + j]
            E[ne, E_VB] = vn * lever
            E[ne, E_VA] = sign * sd_a * lever
            E[ne, E_IMPULSE] = impulse * m1 / lever
            E[ne, E_ELOST] = lost * m1
            E[ne, E_X] = y[Y_X]
            E[ne, E_S] = pos
            E[ne, E_RESIDUAL] = g
            E[ne, E_CONTACT] = 0.0
            E[ne, E_INDEX] = j
            E[ne, E_XD_B] = y[Y_XD]
            E[ne, E_XD_A] = xd_a
            E[ne, E_SD_B] = y[Y_SD]
            E[ne, E_SD_A] = sd_a
            ne += 1
            y[Y_XD] = xd_a
            y[Y_SD] = sd_a
            break
        if not (math.isfinite(y[Y_X]) and math.isfinite(y[Y_S])
                and math.isfinite(y[Y_XD]) and math.isfinite(y[Y_SD])):
            return FAIL_NONFINITE, ns, ne
        if W[W_WIN_ACTIVE] == 0.0 and W[W_WIN_START] <= t1:
            _open_window(W, y)
        _note_x(W, y[Y_X], True)
    return DONE, ns, ne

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
from pendimpact_ros.core.integrator.events import (
    end_contact, first_impact, gap, impact, liftoff, note_event_time, stops_out_of_reach,
)
from pendimpact_ros.core.integrator.layout import (
    DONE, EVENTS_FULL, FAIL_EVENT_CASCADE, FAIL_NONFINITE, FAIL_STEP_UNDERFLOW, NY, SAMPLES_FULL,
    W_DEP_STOP, W_EULER_N, W_EULER_PREV, W_EULER_SDD, W_EULER_T0, W_EULER_XDD, W_FIXED_H, W_FSAL,
    W_H, W_IMPACTS, W_LOSS_IMPACT, W_MODE, W_NEXT_SAMPLE, W_RHS, W_SAMPLE_RATE, W_STEPS, W_T,
    W_THETA, W_VIMP_MAX, W_WIN_ACTIVE, W_WIN_IMPACTS, W_WIN_START, Y_DAMP, Y_S, Y_SD, Y_WORK, Y_X,
    Y_XD,
)
from pendimpact_ros.core.integrator.outputs import (
    emit_samples, emit_samples_here, note_x, open_window, track, write_sample,
)
from pendimpact_ros.core.integrator.vector_field import wrap_phase
from pendimpact_ros.core.model import (
    applied_force, contact_lever, impact_velocities, KIND_CLASSICAL, KIND_PENDULUM, kinetic_energy,
    P_B, P_EULER_DT, P_G, P_KIND, P_L, P_LAM2, P_M1, P_M11, P_MU, P_NSTOPS, P_OMEGA, P_R,
    P_STOP_LABEL, P_STOP_POS, P_STOP_SIGN,
)
from pendimpact_ros.core.records import (
    E_CONTACT, E_ELOST, E_IMPULSE, E_INDEX, E_RESIDUAL, E_S, E_SD_A, E_SD_B, E_STOP, E_T, E_VA,
    E_VB, E_X, E_XD_A, E_XD_B, S_SDD, S_XDD,
)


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
            if not stops_out_of_reach(P, y, y1, K, h, W):
                dense_prepare(P, mode, y, y1, K, h, theta0, W, ys, C)
                have_dense = True
                th_ev, j_ev = first_impact(P, y, C, W, gc)
        else:
            dense_prepare(P, mode, y, y1, K, h, theta0, W, ys, C)
            have_dense = True
            th_ev = liftoff(P, y, C, h, theta0, mode, ys)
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
                ns = emit_samples(P, mode, y, C, t0, h, t1, theta0, W, S, ns, ys, dy)
            track(y, C, have_dense, t0, h, 1.0, y1[Y_X], W, ys)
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
        ns = emit_samples(P, mode, y, C, t0, h, t_ev, theta0, W, S, ns, ys, dy)
        track(y, C, True, t0, h, th_ev, dense1(y, C, th_ev, Y_X), W, ys)
        dense(y, C, th_ev, ys)
        residual = gap(P, ys[Y_S], j_ev) if mode < 0 else 0.0
        for i in range(NY):
            y[i] = ys[i]
        theta_ev = theta0 + om * th_ev * h
        W[W_T] = t_ev
        W[W_THETA] = wrap_phase(theta_ev)
        W[W_FSAL] = 0.0
        if not note_event_time(W, t_ev):
            return FAIL_EVENT_CASCADE, ns, ne
        if mode < 0:
            ne = impact(P, y, j_ev, residual, t_ev, theta_ev, W, E, ne)
        else:
            # The contact force turned tensile: leave the stop with g = g' = g'' = 0.
            end_contact(P, y, W, j_ev)
        if not (math.isfinite(y[Y_X]) and math.isfinite(y[Y_XD])):
            return FAIL_NONFINITE, ns, ne
    ns = emit_samples_here(P, y, W, S, ns, dy)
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
        write_sample(P, -1, tk, ys, W[W_THETA] + om * (tk - t_cur), W, S, ns, dy)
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
            open_window(W, y)
        note_x(W, y[Y_X], True)
    return DONE, ns, ne

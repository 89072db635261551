"""
The paper's explicit Euler scheme (its eq. (7)), to reproduce the paper.

The paper integrates with explicit Euler at a fixed step, with each acceleration lagged
by one step (the mass matrix is decoupled explicitly rather than inverted), and treats
a stop crossed during a step as an impact at the end of that step. It is first order
and locates impacts only to the step; the event-driven driver (event_driven.py) is the
default, and the tests show this scheme converging to it.
"""

from __future__ import annotations

import math

import numpy as np

from pendimpact_ros.core._jit import njit
from pendimpact_ros.core.integrator.events import count_impact, gap, write_event
from pendimpact_ros.core.integrator.layout import (
    DONE, EVENTS_FULL, FAIL_NONFINITE, NY, SAMPLES_FULL, W_EULER_N, W_EULER_PREV, W_EULER_SDD,
    W_EULER_T0, W_EULER_XDD, W_NEXT_SAMPLE, W_RHS, W_SAMPLE_RATE, W_STEPS, W_T, W_THETA,
    W_WIN_ACTIVE, W_WIN_START, Y_DAMP, Y_S, Y_SD, Y_WORK, Y_X, Y_XD,
)
from pendimpact_ros.core.integrator.outputs import note_x, open_window, write_sample
from pendimpact_ros.core.integrator.vector_field import wrap_phase
from pendimpact_ros.core.model import (
    applied_force, contact_lever, impact_velocities, KIND_CLASSICAL, KIND_PENDULUM, kinetic_energy,
    P_B, P_EULER_DT, P_G, P_KIND, P_L, P_LAM2, P_M11, P_MU, P_NSTOPS, P_OMEGA, P_R, P_STOP_POS,
    P_STOP_SIGN,
)
from pendimpact_ros.core.records import S_SDD, S_XDD


@njit
def euler_accels(P: np.ndarray, y: np.ndarray, theta: float, xdd_prev: float,
                 sdd_prev: float) -> tuple[float, float]:
    """
    Return the accelerations (xdd, sdd) of eq. (7) at the state y and phase theta.

    Each acceleration is computed from the previous step's state and the other
    coordinate's previous acceleration, which decouples the mass matrix explicitly
    instead of inverting it.
    """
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
def euler_samples(P: np.ndarray, y: np.ndarray, W: np.ndarray, t_lim: float,
                  S: np.ndarray, ns: int, ys: np.ndarray, dy: np.ndarray) -> int:
    """Write the samples in (t_prev, t_lim], interpolated linearly between grid points."""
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
    back onto the stop. Same outputs and status codes as
    :func:`~pendimpact_ros.core.integrator.event_driven.advance_event`.
    """
    ns = 0
    ne = 0
    dt = P[P_EULER_DT]
    om = P[P_OMEGA]
    ys = np.empty(NY)
    dy = np.empty(NY)
    r = P[P_R]
    lever = contact_lever(P)
    while True:
        t_cur = W[W_EULER_T0] + W[W_EULER_N] * dt
        ns = euler_samples(P, y, W, min(t_cur, t_end), S, ns, ys, dy)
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
        xdd_new, sdd_new = euler_accels(P, y, theta0, xdd, sdd)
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
            count_impact(W, lost, -vn * lever)
            ne = write_event(P, E, ne, t1, j, vn, sign * sd_a, impulse, lost, y[Y_X], g,
                             False, y[Y_XD], xd_a, y[Y_SD], sd_a, math.nan, math.nan,
                             math.nan)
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

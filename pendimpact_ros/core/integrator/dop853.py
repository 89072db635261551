"""
One step of the Dormand-Prince 8(5,3) pair (DOP853) and its continuous extension.

A step from y at t0 to t0 + h costs 12 evaluations of the right-hand side (the 13th, f
at the new point, is the first of the next step: FSAL) and gives the 8th-order solution
with two error estimates, of orders 5 and 3, combined as in DOP853 and controlled on the
mechanical state relative to each coordinate's amplitude so far. Three more evaluations
give the continuous extension of order 7,

    y(t0 + theta h) = y0 + C[0] theta + C[1] theta^2 + ... + C[6] theta^7,

as an ordinary polynomial in theta in [0, 1], so that events can be located on it by
the polynomial root finder (roots.py). The drivers build it only for the steps that
need it. The coefficients are in tableau.py; the step size follows a PI controller.

Arrays: K, shape (NK, NY), the stage derivatives (K[0] is f at the start of the step,
K[12] f at its end); C, shape (NDENSE, NY), the coefficients of the extension.
"""

from __future__ import annotations

import math

import numpy as np

from pendimpact_ros.core._jit import njit
from pendimpact_ros.core.integrator import tableau
from pendimpact_ros.core.integrator.layout import (
    NERR, NY, W_C_VREF, W_ERR_OLD, W_FSAL, W_H, W_REJECTED, W_RHS, W_STEPS, W_YMAX,
)
from pendimpact_ros.core.integrator.vector_field import rhs
from pendimpact_ros.core.model import P_ATOL, P_OMEGA, P_RTOL

# The DOP853 tableau (core/integrator/tableau.py); numba freezes these arrays into the code.
RK_C = tableau.C
RK_A = tableau.A
RK_B = tableau.B
RK_E3 = tableau.E3
RK_E5 = tableau.E5
RK_D = tableau.D
DENSE_BASIS = tableau.DENSE_BASIS
NDENSE = tableau.DENSE_DEGREE       # the extension has the powers theta^1 .. theta^7
NK = tableau.N_STAGES_DENSE         # rows of the stage array K
ERROR_EXPONENT = 1.0 / 8.0          # the error estimate is of order 7
# Weight of the previous error in the PI step-size controller.
PI_BETA = 0.04
# Bounds of the step-size change per step (those of DOP853).
STEP_SHRINK_MAX = 1.0 / 3.0
STEP_GROWTH_MAX = 6.0


@njit
def dense(y0: np.ndarray, C: np.ndarray, theta: float, out: np.ndarray) -> None:
    """Evaluate the extension y0 + sum_k C[k] theta^(k+1) at theta in [0, 1]."""
    for i in range(NY):
        v = C[NDENSE - 1, i]
        for k in range(NDENSE - 2, -1, -1):
            v = v * theta + C[k, i]
        out[i] = y0[i] + theta * v


@njit
def dense1(y0: np.ndarray, C: np.ndarray, theta: float, i: int) -> float:
    """Evaluate component i of the extension at theta in [0, 1]."""
    v = C[NDENSE - 1, i]
    for k in range(NDENSE - 2, -1, -1):
        v = v * theta + C[k, i]
    return float(y0[i] + theta * v)


@njit
def try_step(P: np.ndarray, mode: int, y: np.ndarray, theta0: float, h: float,
             K: np.ndarray, W: np.ndarray, ys: np.ndarray, y1: np.ndarray) -> float:
    """One DOP853 step from y; fills K[1..12] and y1, returns the error norm."""
    om = P[P_OMEGA]
    v_ref = W[W_C_VREF]
    if W[W_FSAL] == 0.0:
        rhs(P, mode, y, theta0, K[0], v_ref)
        W[W_RHS] += 1.0
        W[W_FSAL] = 1.0
    for s in range(1, 12):
        for i in range(NY):
            acc = 0.0
            for j in range(s):
                acc += RK_A[s, j] * K[j, i]
            ys[i] = y[i] + h * acc
        rhs(P, mode, ys, theta0 + om * RK_C[s] * h, K[s], v_ref)
    for i in range(NY):
        acc = 0.0
        for j in range(12):
            acc += RK_B[j] * K[j, i]
        y1[i] = y[i] + h * acc
    rhs(P, mode, y1, theta0 + om * h, K[12], v_ref)
    W[W_RHS] += 12.0
    rtol = P[P_RTOL]
    atol = P[P_ATOL]
    err5 = 0.0
    err3 = 0.0
    for i in range(NERR):
        e5 = 0.0
        e3 = 0.0
        for j in range(13):
            e5 += RK_E5[j] * K[j, i]
            e3 += RK_E3[j] * K[j, i]
        # Relative to the component's amplitude so far, not to its value now: each
        # coordinate of an oscillation crosses zero twice a period, where a scale of
        # |y| would collapse to atol and force a burst of tiny (and rejected) steps.
        sc = atol + rtol * max(W[W_YMAX + i], abs(y1[i]))
        err5 += (e5 / sc) ** 2
        err3 += (e3 / sc) ** 2
    if err5 == 0.0 and err3 == 0.0:
        return 0.0
    # DOP853's estimate: the 5th-order one, damped where the 3rd-order one is larger.
    return abs(h) * err5 / math.sqrt((err5 + 0.01 * err3) * NERR)


@njit
def dense_prepare(P: np.ndarray, mode: int, y: np.ndarray, y1: np.ndarray,
                  K: np.ndarray, h: float, theta0: float, W: np.ndarray, ys: np.ndarray,
                  C: np.ndarray) -> None:
    """Compute the three extra stages and the powers of theta of the extension."""
    om = P[P_OMEGA]
    for s in range(13, NK):
        for i in range(NY):
            acc = 0.0
            for j in range(s):
                acc += RK_A[s, j] * K[j, i]
            ys[i] = y[i] + h * acc
        rhs(P, mode, ys, theta0 + om * RK_C[s] * h, K[s], W[W_C_VREF])
    W[W_RHS] += 3.0
    for i in range(NY):
        dy = y1[i] - y[i]
        f0 = dy
        f1 = h * K[0, i] - dy
        f2 = 2.0 * dy - h * (K[12, i] + K[0, i])
        f3 = 0.0
        f4 = 0.0
        f5 = 0.0
        f6 = 0.0
        for j in range(NK):
            f3 += RK_D[0, j] * K[j, i]
            f4 += RK_D[1, j] * K[j, i]
            f5 += RK_D[2, j] * K[j, i]
            f6 += RK_D[3, j] * K[j, i]
        f3 *= h
        f4 *= h
        f5 *= h
        f6 *= h
        for k in range(NDENSE):
            C[k, i] = (f0 * DENSE_BASIS[0, k] + f1 * DENSE_BASIS[1, k]
                       + f2 * DENSE_BASIS[2, k] + f3 * DENSE_BASIS[3, k]
                       + f4 * DENSE_BASIS[4, k] + f5 * DENSE_BASIS[5, k]
                       + f6 * DENSE_BASIS[6, k])


@njit
def control_step(W: np.ndarray, h: float, err: float, truncated: bool,
                 y1: np.ndarray) -> bool:
    """
    Accept or reject the step of size h with error norm err; set the next step size.

    A rejected step (err > 1) is retried smaller. An accepted one updates the error
    scale W[W_YMAX..] with its end state y1 and proposes the next step in W[W_H]; a step
    ``truncated`` to land on a target time keeps the larger proposal of the two.
    """
    if err > 1.0:
        W[W_REJECTED] += 1.0
        W[W_H] = h * max(0.2, 0.9 * err ** -ERROR_EXPONENT)
        return False
    W[W_STEPS] += 1.0
    for i in range(NERR):
        if abs(y1[i]) > W[W_YMAX + i]:
            W[W_YMAX + i] = abs(y1[i])
    # PI step control (Gustafsson; the exponents Hairer uses for this pair): the
    # memory of the last error damps the oscillation of a pure I controller and
    # keeps rejected steps rare.
    err_old = max(W[W_ERR_OLD], 1e-4)
    e = max(err, 1e-10)
    factor = 0.9 * e ** (-ERROR_EXPONENT + 0.75 * PI_BETA) * err_old ** -PI_BETA
    factor = min(STEP_GROWTH_MAX, max(STEP_SHRINK_MAX, factor))
    W[W_ERR_OLD] = e
    h_next = h * factor
    W[W_H] = max(W[W_H], h_next) if truncated else h_next
    return True

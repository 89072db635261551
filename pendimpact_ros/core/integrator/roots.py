"""
Real roots of a polynomial on [0, 1]: how events are isolated on a step.

Within one step the continuous extension is a polynomial in theta = (t - t0) / h of
degree 7, and so is each gap g_j(theta) and the derivative of x. Their roots are
isolated between critical points (each derivative is monotone between the roots of the
next one), so that a graze, a gap that dips below zero and comes back inside the step
with the same sign at both ends, is found like any other crossing; each isolated root
is then refined by regula falsi with the Illinois modification, to round-off in theta.

A polynomial of degree n is given by its coefficients c[0..n] in increasing powers,
c(theta) = c[0] + c[1] theta + ... + c[n] theta^n. Nothing here knows the model: the
same functions serve the gaps of the rigid stops, and can serve any other event written
as a polynomial in theta.
"""

from __future__ import annotations

import numpy as np

from pendimpact_ros.core._jit import njit

# Refinement ends when the bracket is this narrow relative to its end: about one ulp.
BRACKET_WIDTH = 2e-16
MAX_REFINEMENTS = 200


@njit
def poly_value(c: np.ndarray, n: int, x: float) -> float:
    """Return c(x) for the degree-n polynomial c, by Horner's scheme."""
    v = float(c[n])
    for i in range(n - 1, -1, -1):
        v = v * x + c[i]
    return v


@njit
def falsi_point(a: float, b: float, fa: float, fb: float) -> float:
    """Next point of regula falsi in [a, b]; the midpoint if round-off puts it outside."""
    x = (a * fb - b * fa) / (fb - fa)
    return x if a < x < b else 0.5 * (a + b)


@njit
def illinois(a: float, fa: float, b: float, fb: float, x: float, fx: float,
             x_on_a_side: bool, side: int) -> tuple[float, float, float, float, int]:
    """
    Replace one end of the bracket by x; return (a, fa, b, fb, side).

    The Illinois modification halves the value kept at the end that stays twice in a
    row, so that the bracket shrinks from both sides instead of creeping from one.
    """
    if x_on_a_side:
        if side == -1:
            fb *= 0.5
        return x, fx, b, fb, -1
    if side == 1:
        fa *= 0.5
    return a, fa, x, fx, 1


@njit
def monotone_root(c: np.ndarray, n: int, a: float, b: float, fa: float,
                  fb: float) -> float:
    """
    Root of the degree-n polynomial c on [a, b], where it is monotone, fa > 0 >= fb.

    Regula falsi with the Illinois modification, falling back to bisection when the
    bracket stops shrinking; returns the end of the final bracket where c <= 0, so the
    located event never precedes the crossing.
    """
    side = 0
    for _ in range(MAX_REFINEMENTS):
        if b - a <= BRACKET_WIDTH * max(1.0, abs(b)):
            break
        x = falsi_point(a, b, fa, fb)
        fx = poly_value(c, n, x)
        a, fa, b, fb, side = illinois(a, fa, b, fb, x, fx, fx > 0.0, side)
    return b


@njit
def sign_change_root(c: np.ndarray, n: int, a: float, b: float, fa: float,
                     fb: float) -> float:
    """As :func:`monotone_root`, for either direction of the sign change."""
    if fa > 0.0:
        return monotone_root(c, n, a, b, fa, fb)
    neg = -c[:n + 1]
    return monotone_root(neg, n, a, b, -fa, -fb)


@njit
def roots_in_unit(c: np.ndarray, n: int, out: np.ndarray) -> int:
    """
    Write the real roots in (0, 1) of the polynomial c of degree n, increasing.

    Each derivative is monotone between the roots of the next one, so the roots are
    isolated from the (linear) (n-1)-th derivative down to c itself, with one bracketed
    root finding per monotone interval. Returns how many were written (a root of even
    multiplicity that never changes sign is only found if it falls on a breakpoint;
    roots at 0 and at 1 exactly are not in (0, 1)). ``out`` needs room for n values.
    """
    der = np.zeros((n + 1, n + 1))
    for i in range(n + 1):
        der[0, i] = c[i]
    for k in range(1, n + 1):
        for i in range(n + 1 - k):
            der[k, i] = (i + 1) * der[k - 1, i + 1]
    roots = np.zeros(n + 1)
    found = np.zeros(n + 1)
    nr = 0
    for k in range(n - 1, -1, -1):
        deg = n - k
        nf = 0
        a = 0.0
        fa = poly_value(der[k], deg, a)
        for m in range(nr + 1):
            b = roots[m] if m < nr else 1.0
            fb = poly_value(der[k], deg, b)
            if fa == 0.0 and a > 0.0:
                found[nf] = a
                nf += 1
            elif (fa > 0.0 and fb < 0.0) or (fa < 0.0 and fb > 0.0):
                found[nf] = sign_change_root(der[k], deg, a, b, fa, fb)
                nf += 1
            a, fa = b, fb
        for m in range(nf):
            roots[m] = found[m]
        nr = nf
    for m in range(nr):
        out[m] = roots[m]
    return nr


@njit
def first_descent_root(c: np.ndarray, n: int) -> float:
    """
    First theta in [0, 1] where the polynomial c (c[0] > 0 unless 0) reaches <= 0.

    Returns -1 when it stays positive on [0, 1]. Checking the values at the critical
    points catches a dip below zero between the two ends (grazing).
    """
    if c[0] <= 0.0:
        return 0.0
    bound = c[0]
    for i in range(1, n + 1):
        if c[i] < 0.0:
            bound += c[i]
    if bound > 0.0:
        return -1.0       # positive on [0, 1] whatever theta is: the usual case
    d = np.zeros(max(n, 1))
    for i in range(1, n + 1):
        d[i - 1] = i * c[i]
    crit = np.zeros(max(n, 1))
    nc = roots_in_unit(d, n - 1, crit) if n >= 2 else 0
    a = 0.0
    fa = c[0]
    for k in range(nc + 1):
        b = crit[k] if k < nc else 1.0
        fb = poly_value(c, n, b)
        if fb <= 0.0:
            return monotone_root(c, n, a, b, fa, fb)
        a, fa = b, fb
    return -1.0


@njit
def divide_start_root(c: np.ndarray, n: int, k: int) -> int:
    """
    Divide the polynomial c, which vanishes at 0, by theta^k in place; return its degree.

    If the leading coefficient left is not positive (the polynomial leaves 0 within
    round-off of flat), divide once more, so that the start itself is never reported as
    a root by :func:`first_descent_root`; -1 when nothing is left.
    """
    while k <= n and c[k] <= 0.0:
        k += 1
    if k > n:
        return -1
    for i in range(n - k + 1):
        c[i] = c[i + k]
    return n - k

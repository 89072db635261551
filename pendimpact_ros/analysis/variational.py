"""
Linearisation of the piecewise-smooth flow: state-transition and saltation matrices.

The motion between events is smooth, and a small perturbation dz of the state z =
(x, dx/dt, s, ds/dt) is carried by the state-transition matrix Phi of the variational
equations d Phi/dt = A(t) Phi, A = df/dz along the motion. At an impact the state jumps
and the jump time depends on the perturbation; the saltation matrix (Mueller, "Calculation
of Lyapunov exponents for dynamic systems with discontinuities", Chaos Solitons Fractals
5, 1995; Leine and Nijmeijer, "Dynamics and Bifurcations of Non-Smooth Mechanical
Systems", Springer 2004, ch. 7)

    S = J + (f+ - J f-) grad(h)^T / (grad(h) . f-)

maps the perturbation just before to the one just after, where h(z) = 0 is the stop,
J the Jacobian of the impact law and f-, f+ the vector fields on both sides.

Which flows are linear: the bare structure, the classical absorber in flight (its
eq. (8): d2x/dt2 from the structure alone) and every absorber resting on a stop (s fixed)
are linear with constant coefficients and a harmonic force. With the excitation carried
as (sin theta, cos theta) and a constant 1, they become autonomous and linear in
u = (x, dx/dt, s, ds/dt, sin theta, cos theta, 1), so one matrix exponential gives both
the motion and its Phi exactly. Only the pendulum in flight needs the variational
equations integrated (scipy's DOP853 on the 4 + 16 equations).

Everything is per unit main mass, with the packed constants ``P`` of
:func:`pendimpact_ros.core.model.pack`; theta is the excitation phase [rad].
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
from pendimpact_ros.core import model
from scipy.integrate import solve_ivp

FloatArray = npt.NDArray[np.float64]

#: Tolerances of the variational integration of the pendulum's flight. The motion itself
#: comes from the simulator at every event; these only bound the error of Phi.
VARIATIONAL_RTOL = 1e-10
VARIATIONAL_ATOL = 1e-12

# Indices of the augmented linear state u.
_U_SIN, _U_COS, _U_ONE = 4, 5, 6
NU = 7


def is_linear_in_flight(P: FloatArray) -> bool:
    """Return True when the free flight is linear (no absorber, or the classical one)."""
    return int(P[model.P_KIND]) != model.KIND_PENDULUM


def pendulum_flow(P: FloatArray, z: FloatArray, theta: float) -> tuple[FloatArray, FloatArray]:
    """
    Return f(z) and A = df/dz of the pendulum's free flight.

    The accelerations are those of :func:`pendimpact_ros.core.model.accel_free`,
    differentiated by hand (the tests check A against finite differences of it).

    Returns
    -------
    f : shape (4,)
        (dx/dt, d2x/dt2, ds/dt, d2s/dt2).
    A : shape (4, 4)
        Jacobian of f with respect to (x, dx/dt, s, ds/dt).

    """
    lam2 = P[model.P_LAM2]
    b = P[model.P_B]
    mu = P[model.P_MU]
    length = P[model.P_L]
    g = P[model.P_G]
    m11 = P[model.P_M11]
    x, xd, s, sd = float(z[0]), float(z[1]), float(z[2]), float(z[3])
    sn = math.sin(s)
    cs = math.cos(s)
    q1 = (-lam2 * x - b * xd + P[model.P_P0] * math.sin(theta) + P[model.P_F]
          + mu * length * sd * sd * sn)
    den = m11 - mu * cs * cs
    xdd = (q1 + mu * g * sn * cs) / den
    sdd = -(m11 * g * sn + cs * q1) / (length * den)
    dq1_ds = mu * length * sd * sd * cs
    dq1_dsd = 2.0 * mu * length * sd * sn
    dden_ds = 2.0 * mu * cs * sn
    A = np.zeros((4, 4))
    A[0, 1] = 1.0
    A[2, 3] = 1.0
    A[1, 0] = -lam2 / den
    A[1, 1] = -b / den
    A[1, 2] = (dq1_ds + mu * g * (cs * cs - sn * sn) - xdd * dden_ds) / den
    A[1, 3] = dq1_dsd / den
    ld = length * den
    A[3, 0] = cs * lam2 / ld
    A[3, 1] = cs * b / ld
    A[3, 2] = (-(m11 * g * cs - sn * q1 + cs * dq1_ds) / length - sdd * dden_ds) / den
    A[3, 3] = -cs * dq1_dsd / ld
    return np.array([xd, xdd, sd, sdd]), A


def linear_generator(P: FloatArray, *, contact: bool) -> FloatArray:
    """
    Return G with du/dt = G u for a linear flow, u = (x, x', s, s', sin, cos, 1).

    ``contact`` selects the absorber resting on a stop (s' = 0; the structure carries
    the absorber's mass, ``model.accel_contact``); otherwise the free flight of the bare
    structure or of the classical absorber, which must be linear
    (:func:`is_linear_in_flight`).
    """
    kind = int(P[model.P_KIND])
    G = np.zeros((NU, NU))
    G[0, 1] = 1.0
    om = P[model.P_OMEGA]
    G[_U_SIN, _U_COS] = om
    G[_U_COS, _U_SIN] = -om
    # The structure's force: -lambda^2 x - b x' + p0 sin theta + f (model.structure_force).
    force = np.zeros(NU)
    force[0] = -P[model.P_LAM2]
    force[1] = -P[model.P_B]
    force[_U_SIN] = P[model.P_P0]
    force[_U_ONE] = P[model.P_F]
    if contact:
        G[1] = force / P[model.P_M11]
        return G
    if kind == model.KIND_PENDULUM:
        raise ValueError('the free flight of the pendulum is not linear')
    G[1] = force
    G[2, 3] = 1.0
    if kind == model.KIND_CLASSICAL:
        G[3] = -force
    return G


def expm(A: FloatArray) -> FloatArray:
    """
    Return the matrix exponential of a small square matrix.

    Taylor series after scaling by 2^-k to a 1-norm <= 1/4 (degree 16: a truncation
    below 1e-20), then k squarings. scipy.linalg.expm would do as well, but its BLAS
    starts threads whose start-up costs milliseconds per call on a busy machine, and
    these matrices are 7 x 7.
    """
    norm = float(np.max(np.sum(np.abs(A), axis=0))) if A.size else 0.0
    k = max(0, math.ceil(math.log2(norm / 0.25))) if norm > 0.25 else 0
    X = A / (2.0 ** k)
    n = A.shape[0]
    E = np.eye(n)
    term = np.eye(n)
    for degree in range(1, 17):
        term = term @ X / degree
        E = E + term
    for _ in range(k):
        E = E @ E
    return E


def augment(z: FloatArray, theta: float) -> FloatArray:
    """Return u = (z, sin theta, cos theta, 1) for :func:`linear_generator`."""
    return np.array([z[0], z[1], z[2], z[3], math.sin(theta), math.cos(theta), 1.0])


def linear_stm(G: FloatArray, duration: float,
               u0: FloatArray) -> tuple[FloatArray, FloatArray]:
    """
    Return the end state and Phi of a linear flow over ``duration`` [s].

    Returns
    -------
    z1 : shape (4,)
        The mechanical state at the end.
    Phi : shape (4, 4)
        Its state-transition matrix (the homogeneous block of expm(G t)).

    """
    E = expm(G * duration)
    return (E @ u0)[:4], E[:4, :4].copy()


def pendulum_stm(P: FloatArray, z0: FloatArray, theta0: float,
                 duration: float) -> tuple[FloatArray, FloatArray]:
    """
    Integrate the pendulum's free flight and its variational equations.

    Parameters
    ----------
    P
        Packed constants (``model.pack``).
    z0 : shape (4,)
        State at the start of the flight.
    theta0
        Excitation phase at the start [rad].
    duration
        Length of the flight [s], >= 0.

    Returns
    -------
    z1, Phi
        The state at the end and the state-transition matrix, shape (4,) and (4, 4).

    """
    if duration <= 0.0:
        return np.array(z0, dtype=float), np.eye(4)
    om = float(P[model.P_OMEGA])

    def rhs(t: float, y: FloatArray) -> FloatArray:
        f, A = pendulum_flow(P, y[:4], theta0 + om * t)
        out = np.empty(20)
        out[:4] = f
        out[4:] = (A @ y[4:].reshape(4, 4)).ravel()
        return out

    y0 = np.concatenate([np.asarray(z0, dtype=float), np.eye(4).ravel()])
    solution = solve_ivp(rhs, (0.0, duration), y0, method='DOP853',
                         rtol=VARIATIONAL_RTOL, atol=VARIATIONAL_ATOL)
    if not solution.success:
        raise ArithmeticError(f'the variational equations failed: {solution.message}')
    end = solution.y[:, -1]
    return end[:4].copy(), end[4:].reshape(4, 4).copy()


def free_field(P: FloatArray, z: FloatArray, theta: float) -> FloatArray:
    """Return the free-flight vector field f(z) = (x', x'', s', s'') at phase theta."""
    xdd, sdd = model.accel_free(P, float(z[0]), float(z[1]), float(z[2]), float(z[3]),
                                theta)
    return np.array([z[1], xdd, z[3], sdd])


def contact_field(P: FloatArray, z: FloatArray, theta: float) -> FloatArray:
    """Return the vector field of the absorber resting on a stop: s' = s'' = 0."""
    xdd = model.accel_contact(P, float(z[0]), float(z[1]), theta)
    return np.array([z[1], xdd, 0.0, 0.0])


def impact_saltation(P: FloatArray, theta: float, before: FloatArray, after: FloatArray,
                     *, contact_after: bool) -> FloatArray:
    """
    Return the saltation matrix of an impact on a stop (a gap g = sigma (s - b)).

    Parameters
    ----------
    P
        Packed constants (``model.pack``).
    theta
        Excitation phase at the impact [rad].
    before, after : shape (4,)
        The state just before and just after, as the simulator recorded them; the
        restitution actually applied is -ds/dt(after) / ds/dt(before) (r, or 0 for the
        plastic impact that ends an accumulation in persistent contact).
    contact_after
        True when the absorber rests on the stop after the impact, so the vector
        field after is the constrained one.

    """
    sd_b = float(before[3])
    if sd_b == 0.0:
        raise ArithmeticError('an impact without normal speed has no saltation matrix')
    r = -float(after[3]) / sd_b
    s = float(before[2])
    m11, m12, _ = model.mass_entries(P, s, True)
    # d(m12/m11)/ds: the pendulum's m12 = mu l cos s; the classical absorber's is constant.
    dm12 = (-P[model.P_MU] * P[model.P_L] * math.sin(s)
            if int(P[model.P_KIND]) == model.KIND_PENDULUM else 0.0)
    # The impact law (model.impact_velocities): x'+ = x' + (1 + r) s' m12 / m11, s'+ = -r s'.
    J = np.eye(4)
    J[1, 2] = (1.0 + r) * sd_b * dm12 / m11
    J[1, 3] = (1.0 + r) * m12 / m11
    J[3, 3] = -r
    f_before = free_field(P, before, theta)
    f_after = (contact_field(P, after, theta) if contact_after
               else free_field(P, after, theta))
    # grad h = (0, 0, sigma, 0), so grad(h) . f- = sigma s'- and sigma cancels.
    S = J.copy()
    S[:, 2] += (f_after - J @ f_before) / sd_b
    return S

"""
The right-hand side the integrator steps: dy/dt in each contact mode.

The model (core/model.py) gives the accelerations in generalized coordinates; this
module writes them as the derivative of the integrator's state y (layout.py), with the
two energy integrals that ride along: the input work, d/dt = f(theta) dx/dt, and the
damping loss, d/dt = b (dx/dt)^2, both per unit main mass. In free flight (mode -1)
both coordinates move freely; resting on stop j (mode j >= 0) the absorber moves with
the main mass, ds/dt = 0, and the contact force is what keeps it there. In a compliant
contact with stop j (mode MODE_COMPLIANT + j) both move freely under the contact force
besides, applied as the generalized force F l_c grad g_j (core/model.py), and two more
integrals ride along: the energy the contact dissipates and its impulse.

Time enters through the excitation phase theta, which advances at the excitation
frequency: theta(t0 + dt) = theta(t0) + Omega dt.
"""

from __future__ import annotations

import math

import numpy as np

from pendimpact_ros.core._jit import njit
from pendimpact_ros.core.integrator.layout import (
    MODE_COMPLIANT, Y_CIMP, Y_CLOSS, Y_DAMP, Y_S, Y_SD, Y_WORK, Y_X, Y_XD,
)
from pendimpact_ros.core.model import (
    accel_contact, accel_free, accel_of_normal_force, applied_force, contact_lever,
    contact_terms, P_B, P_STOP_SIGN,
)

TWO_PI = 2.0 * math.pi


@njit
def rhs(P: np.ndarray, mode: int, y: np.ndarray, theta: float, out: np.ndarray,
        v_ref: float) -> None:
    """
    Write dy/dt at the state y and excitation phase theta [rad] into ``out``.

    ``v_ref`` [m/s] is the compliant contact's reference speed (hunt_crossley), unused in
    the other modes.
    """
    xd = y[Y_XD]
    out[Y_CLOSS] = 0.0
    out[Y_CIMP] = 0.0
    if mode < 0:
        xdd, sdd = accel_free(P, y[Y_X], xd, y[Y_S], y[Y_SD], theta)
        out[Y_S] = y[Y_SD]
    elif mode >= MODE_COMPLIANT:
        j = mode - MODE_COMPLIANT
        s = y[Y_S]
        sd = y[Y_SD]
        xdd, sdd = accel_free(P, y[Y_X], xd, s, sd, theta)
        force, dissipation = contact_terms(P, s, sd, j, v_ref)
        dxdd, dsdd = accel_of_normal_force(P, s, contact_lever(P) * P[P_STOP_SIGN + 2 * j]
                                           * force)
        xdd += dxdd
        sdd += dsdd
        out[Y_S] = sd
        out[Y_CLOSS] = dissipation
        out[Y_CIMP] = force
    else:
        xdd = accel_contact(P, y[Y_X], xd, theta)
        sdd = 0.0
        out[Y_S] = 0.0
    out[Y_X] = xd
    out[Y_XD] = xdd
    out[Y_SD] = sdd
    out[Y_WORK] = applied_force(P, theta) * xd
    out[Y_DAMP] = P[P_B] * xd * xd


@njit
def wrap_phase(theta: float) -> float:
    """Return the excitation phase theta [rad] brought into [0, 2 pi)."""
    if theta >= TWO_PI or theta < 0.0:
        return theta - TWO_PI * math.floor(theta / TWO_PI)
    return theta

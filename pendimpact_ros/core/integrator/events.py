"""
Events within a step and what they do: gaps, impacts, persistent contact.

* The gaps g_j = sigma_j (s - b_j) >= 0 of the stops are linear in s, so on a step they
  are polynomials in theta like the continuous extension (dop853.py); the first root in
  the step is found by roots.first_descent_root, which catches a graze (a gap that dips
  below zero and comes back inside one step) as well as a crossing.
* A free flight that starts on a stop has g = 0 at its own start. The gap polynomial is
  divided by theta^k there (k = 1 after a bounce, 2 when leaving from rest, 3 when a
  contact phase ends), which removes the root at the start without hiding a return
  inside the same step.
* An impact follows Newton's law at the contact (model.impact_velocities). Persistent
  contact begins when an impact sequence would accumulate (its next bounce would be
  shorter than the shortest flight resolved) or the absorber rests on a stop that the
  free motion presses into; the constrained motion is integrated with ds/dt = 0, and the
  contact ends where its force turns tensile (a root of the force, which is not a
  polynomial in theta: bracketed on points of the step and refined by regula falsi).

The contact mode lives in W[W_MODE] (layout.py): -1 in flight, j resting on stop j;
W[W_DEP_STOP] and W[W_DEP_ORDER] name the stop just left and the k above.
"""

from __future__ import annotations

import math

import numpy as np

from pendimpact_ros.core._jit import njit
from pendimpact_ros.core.integrator.dop853 import dense, NDENSE
from pendimpact_ros.core.integrator.layout import (
    W_CONTACTS, W_DEP_ORDER, W_DEP_STOP, W_FSAL, W_IMPACTS, W_LAST_EVENT_T, W_LAST_IMPACT_STOP,
    W_LAST_IMPACT_T, W_LOSS_IMPACT, W_MODE, W_PEN_STOP, W_SAME_TIME, W_THETA, W_VIMP_MAX,
    W_WIN_ACTIVE, W_WIN_IMPACTS, Y_S, Y_SD, Y_X, Y_XD,
)
from pendimpact_ros.core.integrator.roots import (
    falsi_point, first_descent_root, illinois, MAX_REFINEMENTS,
)
from pendimpact_ros.core.integrator.vector_field import TWO_PI
from pendimpact_ros.core.model import (
    contact_force, contact_lever, impact_velocities, KIND_PENDULUM, kinetic_energy,
    normal_accel_free, P_G, P_KIND, P_L, P_LAM2, P_M1, P_NSTOPS, P_OMEGA, P_R, P_STOP_LABEL,
    P_STOP_POS, P_STOP_SIGN,
)
from pendimpact_ros.core.records import (
    E_CONTACT, E_DURATION, E_ELOST, E_FORCE_MAX, E_IMPULSE, E_INDEX, E_PENETRATION_MAX,
    E_RESIDUAL, E_S, E_SD_A, E_SD_B, E_STOP, E_T, E_VA, E_VB, E_X, E_XD_A, E_XD_B,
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
# Two events closer than this, relative to the time, are at one instant.
SAME_TIME = 1e-13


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


# -- the contact mode ---------------------------------------------------------------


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
def begin_contact(W: np.ndarray, j: int) -> None:
    """Enter a contact phase on stop j: from now on the absorber rests on it."""
    W[W_MODE] = j
    W[W_CONTACTS] += 1.0


@njit
def leave_stop(W: np.ndarray, j: int, order: float) -> None:
    """
    Fly free from stop j, on which the flight starts with g = 0.

    ``order`` is the k of g ~ theta^k at the start: 1 after a bounce (g' > 0), 2 when
    leaving from rest (g' = 0, g'' > 0), 3 at the end of a contact phase (g' = g'' = 0).
    """
    W[W_MODE] = -1.0
    W[W_DEP_STOP] = j
    W[W_DEP_ORDER] = order


@njit
def end_contact(P: np.ndarray, y: np.ndarray, W: np.ndarray, j: int) -> None:
    """End the contact phase on stop j: its force has turned tensile."""
    y[Y_S] = P[P_STOP_POS + 2 * j]
    y[Y_SD] = 0.0
    leave_stop(W, j, 3.0)


@njit
def note_event_time(W: np.ndarray, t: float) -> bool:
    """Count an event at t [s]; False when too many have happened at one instant."""
    if t - W[W_LAST_EVENT_T] <= SAME_TIME * max(1.0, abs(t)):
        W[W_SAME_TIME] += 1.0
        if W[W_SAME_TIME] > MAX_EVENTS_AT_ONE_TIME:
            return False
    else:
        W[W_SAME_TIME] = 0.0
    W[W_LAST_EVENT_T] = t
    return True


# -- locating events in a step ------------------------------------------------------


@njit
def stops_out_of_reach(P: np.ndarray, y: np.ndarray, y1: np.ndarray, K: np.ndarray,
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
    if dep >= 0 or W[W_PEN_STOP] >= 0.0:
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


@njit
def gap_polynomial(P: np.ndarray, y: np.ndarray, C: np.ndarray, W: np.ndarray, j: int,
                   gc: np.ndarray) -> int:
    """
    Write g_j(theta) on the step into gc (increasing powers); return its degree.

    For the stop just left, g_j / theta^k instead, which has no root at the start;
    -1 when nothing is left of it (the departure is within round-off).
    """
    sign = P[P_STOP_SIGN + 2 * j]
    gc[0] = gap(P, y[Y_S], j)
    for i in range(NDENSE):
        gc[i + 1] = sign * C[i, Y_S]
    n = NDENSE
    if j == int(W[W_DEP_STOP]):
        # Leaving this stop: g = 0 at theta = 0 by construction. Divide by theta^k
        # so that the root at the start disappears; if the leading coefficient
        # left is not positive (the departure is within round-off), divide once
        # more rather than report the start itself as a return.
        k = int(W[W_DEP_ORDER])
        while k <= NDENSE and gc[k] <= 0.0:
            k += 1
        if k > NDENSE:
            return -1
        for i in range(n - k + 1):
            gc[i] = gc[i + k]
        n -= k
    return n


@njit
def first_impact(P: np.ndarray, y: np.ndarray, C: np.ndarray, W: np.ndarray,
                 gc: np.ndarray) -> tuple[float, int]:
    """Earliest theta in [0, 1] at which a gap closes, and the stop; (-1, -1) if none."""
    best = -1.0
    best_j = -1
    inside = int(W[W_PEN_STOP])
    for j in range(int(P[P_NSTOPS])):
        if j == inside:
            continue      # still inside it after a compliant contact: contact.py watches it
        n = gap_polynomial(P, y, C, W, j, gc)
        if n < 0:
            continue
        th = first_descent_root(gc, n)
        if th >= 0.0 and (best < 0.0 or th < best):
            best = th
            best_j = j
    return best, best_j


@njit
def liftoff(P: np.ndarray, y: np.ndarray, C: np.ndarray, h: float, theta0: float,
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
            for _ in range(MAX_REFINEMENTS):
                if b - a <= 2e-16:
                    break
                x = falsi_point(a, b, fa, fb)
                dense(y, C, x, ys)
                fx = contact_force(P, ys[Y_X], ys[Y_XD], j, theta0 + om * x * h)
                a, fa, b, fb, side = illinois(a, fa, b, fb, x, fx, fx >= 0.0, side)
            return b
        a, fa = b, fb
    return -1.0


# -- the impact law -----------------------------------------------------------------


@njit
def impact_law(P: np.ndarray, x: float, xd_b: float, sd_b: float, j: int, r: float,
               theta: float,
               min_flight: float) -> tuple[float, float, float, float, bool]:
    """
    Velocities after an impact on stop j, and whether a contact phase begins.

    Newton's law at the contact with restitution r, for the absorber on the stop with
    normal speed sigma_j sd_b < 0 before. If the free motion then presses it onto the
    stop and its next bounce would be shorter than ``min_flight`` [s], the impact is
    plastic instead (the remaining bounces would dissipate exactly this normal kinetic
    energy) and the absorber rests on the stop.

    Returns
    -------
    xd_a, sd_a, impulse, vn_a, contact
        Velocities after, the impulse per unit mass on the absorber's coordinate, the
        normal speed after, and True when a contact phase begins.

    """
    pos = P[P_STOP_POS + 2 * j]
    vn = P[P_STOP_SIGN + 2 * j] * sd_b
    xd_a, sd_a, impulse = impact_velocities(P, xd_b, pos, sd_b, j, r)
    vn_a = -r * vn
    an = normal_accel_free(P, x, xd_a, pos, sd_a, j, theta)
    if an < 0.0 and (vn_a <= 0.0 or 2.0 * vn_a <= -an * min_flight):
        xd_a, sd_a, impulse = impact_velocities(P, xd_b, pos, sd_b, j, 0.0)
        return xd_a, 0.0, impulse, 0.0, True
    return xd_a, sd_a, impulse, vn_a, False


@njit
def count_impact(W: np.ndarray, lost: float, speed: float) -> None:
    """Add an impact to the run accumulators: its energy loss [J/kg] and speed [m/s]."""
    W[W_LOSS_IMPACT] += lost
    W[W_IMPACTS] += 1.0
    if speed > W[W_VIMP_MAX]:
        W[W_VIMP_MAX] = speed
    if W[W_WIN_ACTIVE] != 0.0:
        W[W_WIN_IMPACTS] += 1.0


@njit
def write_event(P: np.ndarray, E: np.ndarray, ne: int, t: float, j: int, vn: float,
                vn_a: float, impulse: float, lost: float, x: float, residual: float,
                contact: bool, xd_b: float, xd_a: float, sd_b: float,
                sd_a: float, duration: float, force_max: float, penetration_max: float) -> int:
    """
    Write the record of an impact on stop j into row ne of E; return the new count.

    The values come per unit main mass and in the absorber's coordinate (vn, vn_a the
    normal speeds before and after, impulse, lost the energy lost, force_max), and are
    written as core/records.py defines the row: at the contact point and in SI. A rigid
    impact passes NaN for the duration, force and penetration [m]. Nothing is written
    when E is full.
    """
    if ne >= E.shape[0]:
        return ne
    m1 = P[P_M1]
    lever = contact_lever(P)
    E[ne, E_T] = t
    E[ne, E_STOP] = P[P_STOP_LABEL + j]
    E[ne, E_VB] = vn * lever
    E[ne, E_VA] = vn_a * lever
    E[ne, E_IMPULSE] = impulse * m1 / lever
    E[ne, E_ELOST] = lost * m1
    E[ne, E_X] = x
    E[ne, E_S] = P[P_STOP_POS + 2 * j]
    E[ne, E_RESIDUAL] = residual
    E[ne, E_CONTACT] = 1.0 if contact else 0.0
    E[ne, E_INDEX] = j
    E[ne, E_XD_B] = xd_b
    E[ne, E_XD_A] = xd_a
    E[ne, E_SD_B] = sd_b
    E[ne, E_SD_A] = sd_a
    E[ne, E_DURATION] = duration
    E[ne, E_FORCE_MAX] = force_max * m1
    E[ne, E_PENETRATION_MAX] = penetration_max
    return ne + 1


@njit
def impact(P: np.ndarray, y: np.ndarray, j: int, residual: float, t: float,
           theta: float, W: np.ndarray, E: np.ndarray, ne: int) -> int:
    """Apply the impact or touch at stop j to y; write its event; return the count."""
    sign = P[P_STOP_SIGN + 2 * j]
    pos = P[P_STOP_POS + 2 * j]
    y[Y_S] = pos          # on the stop exactly: the root is known to round-off
    vn = sign * y[Y_SD]
    W[W_DEP_STOP] = -1.0
    W[W_MODE] = -1.0
    if vn >= 0.0:
        # A touch without approach (a graze at zero speed, or a crossing within
        # round-off while moving away): no impulse. Rest or leave.
        an = normal_accel_free(P, y[Y_X], y[Y_XD], pos, y[Y_SD], j, theta)
        if vn == 0.0 and an < 0.0:
            begin_contact(W, j)
        else:
            leave_stop(W, j, 1.0 if vn > 0.0 else 2.0)
        return ne
    t_before = kinetic_energy(P, y[Y_XD], pos, y[Y_SD])
    xd_b = y[Y_XD]
    sd_b = y[Y_SD]
    r = P[P_R]
    min_flight = MIN_FLIGHT_FRACTION * time_scale(P)
    if W[W_LAST_IMPACT_STOP] >= 0.0 and t - W[W_LAST_IMPACT_T] < min_flight:
        r = 0.0       # the flight that ends here was too short to resolve
    W[W_LAST_IMPACT_T] = t
    W[W_LAST_IMPACT_STOP] = j
    xd_a, sd_a, impulse, vn_a, contact = impact_law(P, y[Y_X], xd_b, sd_b, j, r, theta,
                                                    min_flight)
    y[Y_XD] = xd_a
    y[Y_SD] = sd_a
    if contact:
        begin_contact(W, j)
    else:
        leave_stop(W, j, 1.0 if vn_a > 0.0 else 2.0)
    lost = t_before - kinetic_energy(P, xd_a, pos, sd_a)
    count_impact(W, lost, -vn * contact_lever(P))
    return write_event(P, E, ne, t, j, vn, vn_a, impulse, lost, y[Y_X], residual, contact,
                       xd_b, xd_a, sd_b, sd_a, math.nan, math.nan, math.nan)

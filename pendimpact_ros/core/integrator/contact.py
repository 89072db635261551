"""
Compliant contact in the event-driven driver: its onset, its steps, its end.

With ``model.contact`` hunt_crossley or kelvin_voigt a stop is not met by an impact but
by a contact force at the contact point (core/model.py). Its course, in contact modes
(layout.py):

* **Onset**: the gap closes in flight (the same root of the gap polynomial as a rigid
  impact, events.first_impact). The absorber enters mode MODE_COMPLIANT + j and the
  force acts; the approach speed v- is kept, hunt_crossley's v_ref = max(v-, the floor
  of model.P_CV_FLOOR). A touch without approach speed is what it is with rigid stops:
  the absorber rests on the stop, or leaves it.
* **In contact** the step size comes from the error estimate, as anywhere; the first
  step is started at a fraction of the contact's time scale. On every step the peak
  force and the deepest penetration are located on the continuous extension.
* **End**: where the penetration returns to 0 (d = 0, and with it F = 0 for
  hunt_crossley), or where the force would turn tensile with d > 0 (F = 0: the
  damping cancels the spring; always before d = 0 for kelvin_voigt). Both are roots of
  polynomials in theta on the step (d and dd are components of the extension, and the
  tensile condition is linear in them: 1 + D dd / v_ref = 0, or k d + c dd = 0), found
  to round-off by roots.first_descent_root. After an end at F = 0 the absorber flies
  free while still inside the stop's undeformed surface (W_PEN_STOP), the energy still
  stored in the contact counted as lost (the stop's surface does not push back); that
  flight ends where it comes out (d = 0), or where it turns back in, and then settles.
* **Settling**: a contact that carries a load the rigid stop would carry and whose
  oscillation about the static penetration could at most launch a bounce shorter than
  the shortest flight the model resolves (events.MIN_FLIGHT_FRACTION, the rigid rule)
  settles: the absorber is put on the stop and rests on it as with rigid stops
  (persistent contact), its normal speed removed with momentum kept, the energy
  difference counted as lost. So does a contact that ends with a separation speed the
  rigid rule would take as plastic. Without this a resting absorber would sit on a stiff
  spring, and an explicit integrator would crawl at the contact's own frequency.

Every contact is one record (core/records.py), written where it ends or settles.
"""

from __future__ import annotations

import numpy as np

from pendimpact_ros.core._jit import njit
from pendimpact_ros.core.integrator.dop853 import dense1, NDENSE
from pendimpact_ros.core.integrator.events import (
    begin_contact, count_impact, impact, leave_stop, MIN_FLIGHT_FRACTION, time_scale,
    write_event,
)
from pendimpact_ros.core.integrator.layout import (
    MODE_COMPLIANT, MODE_FREE, W_C_DMAX, W_C_FMAX, W_C_FRESH, W_C_LOSS0, W_C_RESIDUAL, W_C_SD_B,
    W_C_T0, W_C_VREF, W_C_X, W_C_XD_B, W_CD_MIN, W_CF_MAX, W_DEP_STOP, W_H,
    W_LOSS_IMPACT, W_MODE, W_PEN_MAX, W_PEN_STOP, Y_CIMP, Y_CLOSS, Y_S, Y_SD, Y_X, Y_XD,
)
from pendimpact_ros.core.integrator.roots import (
    BRACKET_WIDTH, divide_start_root, falsi_point, first_descent_root, illinois, MAX_REFINEMENTS,
)
from pendimpact_ros.core.model import (
    contact_elastic_energy, contact_force, CONTACT_HUNT_CROSSLEY, contact_lever, CONTACT_RIGID,
    contact_time_scale, impact_velocities, kinetic_energy, normal_accel_free, normal_force,
    P_CC, P_CD, P_CK, P_CM, P_CN, P_CONTACT, P_CV_FLOOR, P_STOP_POS, P_STOP_SIGN, penetration,
    potential_energy,
)

# Ends of a contact, and of a flight inside a stop.
END_SURFACE = 1     # the penetration is back to 0
END_FORCE = 2       # the force would turn tensile inside the stop
END_EXIT = 3        # a flight inside the stop comes out of it
END_REVERSAL = 4    # a flight inside the stop turns back in
# The first step of a contact, as a fraction of its time scale (model.contact_time_scale):
# the error estimate takes over from there.
FIRST_STEP_FRACTION = 0.01
# The largest growth of the step from one step to the next inside a contact.
CONTACT_GROWTH_MAX = 2.0


@njit
def meet_stop(P: np.ndarray, y: np.ndarray, j: int, residual: float, t: float,
              theta: float, W: np.ndarray, E: np.ndarray, ne: int) -> int:
    """Meet stop j, whose gap closes at t: an impact, or the onset of a compliant contact."""
    vn = P[P_STOP_SIGN + 2 * j] * y[Y_SD]
    if int(P[P_CONTACT]) == CONTACT_RIGID or vn >= 0.0:
        return impact(P, y, j, residual, t, theta, W, E, ne)
    y[Y_S] = P[P_STOP_POS + 2 * j]      # on the stop exactly: the root is known to round-off
    speed = -vn * contact_lever(P)
    W[W_MODE] = MODE_COMPLIANT + j
    W[W_DEP_STOP] = -1.0
    W[W_C_T0] = t
    W[W_C_VREF] = max(speed, P[P_CV_FLOOR])
    W[W_C_FMAX] = 0.0
    W[W_C_DMAX] = 0.0
    W[W_C_LOSS0] = y[Y_CLOSS]
    W[W_C_X] = y[Y_X]
    W[W_C_XD_B] = y[Y_XD]
    W[W_C_SD_B] = y[Y_SD]
    W[W_C_RESIDUAL] = residual
    W[W_C_FRESH] = 1.0
    y[Y_CIMP] = 0.0
    W[W_H] = min(W[W_H], FIRST_STEP_FRACTION * contact_time_scale(P, speed))
    count_impact(W, 0.0, speed)
    return ne


# -- the ends, as roots on a step --------------------------------------------------------


@njit
def contact_end(P: np.ndarray, y: np.ndarray, C: np.ndarray, W: np.ndarray,
                gc: np.ndarray, j: int) -> tuple[float, int]:
    """First theta in [0, 1] where the contact with stop j ends, and how; (-1, 0): none."""
    lever_sign = contact_lever(P) * P[P_STOP_SIGN + 2 * j]
    pos = P[P_STOP_POS + 2 * j]
    fresh = W[W_C_FRESH] != 0.0
    # The penetration d(theta) / l_c, which starts at 0 on the contact's first step.
    sign = P[P_STOP_SIGN + 2 * j]
    gc[0] = -sign * (y[Y_S] - pos)
    for i in range(NDENSE):
        gc[i + 1] = -sign * C[i, Y_S]
    n = divide_start_root(gc, NDENSE, 1) if fresh else NDENSE
    th_d = first_descent_root(gc, n) if n >= 0 else -1.0
    # Where the force would turn tensile: a polynomial too.
    if int(P[P_CONTACT]) == CONTACT_HUNT_CROSSLEY:
        scale = -lever_sign * P[P_CD] / W[W_C_VREF]
        gc[0] = 1.0 + scale * y[Y_SD]
        for i in range(NDENSE):
            gc[i + 1] = scale * C[i, Y_SD]
    else:
        k = P[P_CK]
        c = P[P_CC]
        gc[0] = -lever_sign * (k * (y[Y_S] - pos) + c * y[Y_SD])
        for i in range(NDENSE):
            gc[i + 1] = -lever_sign * (k * C[i, Y_S] + c * C[i, Y_SD])
    n = NDENSE
    if fresh and gc[0] <= 0.0:
        n = divide_start_root(gc, NDENSE, 1)    # undamped: k d starts at 0 like d
    th_f = first_descent_root(gc, n) if n >= 0 else -1.0
    if th_d >= 0.0 and (th_f < 0.0 or th_d <= th_f):
        return th_d, END_SURFACE
    if th_f >= 0.0:
        return th_f, END_FORCE
    return -1.0, 0


@njit
def inside_end(P: np.ndarray, y: np.ndarray, C: np.ndarray, W: np.ndarray,
               gc: np.ndarray) -> tuple[float, int]:
    """For a flight inside a stop: where it comes out or turns back in; (-1, 0): neither."""
    j = int(W[W_PEN_STOP])
    sign = P[P_STOP_SIGN + 2 * j]
    gc[0] = -sign * (y[Y_S] - P[P_STOP_POS + 2 * j])
    for i in range(NDENSE):
        gc[i + 1] = -sign * C[i, Y_S]
    th_out = first_descent_root(gc, NDENSE)
    gc[0] = sign * y[Y_SD]
    for i in range(NDENSE):
        gc[i + 1] = sign * C[i, Y_SD]
    th_back = first_descent_root(gc, NDENSE)
    if th_out >= 0.0 and (th_back < 0.0 or th_out <= th_back):
        return th_out, END_EXIT
    if th_back >= 0.0:
        return th_back, END_REVERSAL
    return -1.0, 0


# -- what a contact reports ----------------------------------------------------------------


@njit
def _value_and_slope(y: np.ndarray, C: np.ndarray, theta: float,
                     i: int) -> tuple[float, float]:
    # Component i of the extension and its derivative in theta.
    v = C[NDENSE - 1, i]
    dv = NDENSE * C[NDENSE - 1, i]
    for k in range(NDENSE - 2, -1, -1):
        v = v * theta + C[k, i]
        if k > 0:
            dv = dv * theta + (k + 1) * C[k, i]
        else:
            dv = dv * theta + C[0, i]
    return y[i] + theta * v, dv


@njit
def _slope(P: np.ndarray, y: np.ndarray, C: np.ndarray, theta: float, j: int,
           v_ref: float, of_force: bool) -> float:
    """
    Return the sign-carrying slope in theta of the penetration, or of the contact force.

    For the force that is dF/dtheta itself (kelvin_voigt, linear in d and dd) or
    dF/dtheta / (k d^(n-1)) = n d' (1 + D dd / v_ref) + d D dd' / v_ref (hunt_crossley):
    both are positive multiples, so their roots are the force's extrema.
    """
    s, s1 = _value_and_slope(y, C, theta, Y_S)
    lever_sign = contact_lever(P) * P[P_STOP_SIGN + 2 * j]
    d1 = -lever_sign * s1
    if not of_force:
        return float(d1)
    sd, sd1 = _value_and_slope(y, C, theta, Y_SD)
    dd = -lever_sign * sd
    dd1 = -lever_sign * sd1
    if int(P[P_CONTACT]) != CONTACT_HUNT_CROSSLEY:
        return float(P[P_CK] * d1 + P[P_CC] * dd1)
    d = -lever_sign * (s - P[P_STOP_POS + 2 * j])
    if d <= 0.0:
        return float(d1)    # no force outside the stop: it grows as the absorber goes in
    damping = P[P_CD] / v_ref
    return float(P[P_CN] * d1 * (1.0 + damping * dd) + d * damping * dd1)


@njit
def _peak(P: np.ndarray, y: np.ndarray, C: np.ndarray, th_end: float, j: int,
          v_ref: float, of_force: bool) -> float:
    """Return theta of a maximum inside [0, th_end] (slope + to -), or -1 if none."""
    a = 0.0
    fa = _slope(P, y, C, a, j, v_ref, of_force)
    b = th_end
    fb = _slope(P, y, C, b, j, v_ref, of_force)
    if not (fa > 0.0 and fb <= 0.0):
        return -1.0
    side = 0
    for _ in range(MAX_REFINEMENTS):
        if b - a <= BRACKET_WIDTH * max(1.0, b):
            break
        x = falsi_point(a, b, fa, fb)
        fx = _slope(P, y, C, x, j, v_ref, of_force)
        a, fa, b, fb, side = illinois(a, fa, b, fb, x, fx, fx > 0.0, side)
    return b


@njit
def track_contact(P: np.ndarray, y: np.ndarray, C: np.ndarray, th_end: float, j: int,
                  W: np.ndarray) -> None:
    """
    Take the peak force and the deepest penetration on theta in [0, th_end] into W.

    Each is the larger of its value at the end of the interval and at a maximum inside
    it, located to round-off as the root of its slope (the value at the start was the end
    of the step before).
    """
    v_ref = W[W_C_VREF]
    for of_force in (False, True):
        th = _peak(P, y, C, th_end, j, v_ref, of_force)
        for at in (th_end, th):
            if at < 0.0:
                continue
            s = dense1(y, C, at, Y_S)
            if of_force:
                value = normal_force(P, s, dense1(y, C, at, Y_SD), j, v_ref)
                if value > W[W_C_FMAX]:
                    W[W_C_FMAX] = value
            else:
                value = penetration(P, s, j)
                if value > W[W_C_DMAX]:
                    W[W_C_DMAX] = value


@njit
def _write_contact(P: np.ndarray, y: np.ndarray, W: np.ndarray, E: np.ndarray, ne: int,
                   t: float, j: int, vn_a: float, lost_extra: float, settled: bool) -> int:
    duration = t - W[W_C_T0]
    if W[W_C_FMAX] > W[W_CF_MAX]:
        W[W_CF_MAX] = W[W_C_FMAX]
    if W[W_C_DMAX] > W[W_PEN_MAX]:
        W[W_PEN_MAX] = W[W_C_DMAX]
    if not settled and duration < W[W_CD_MIN]:
        W[W_CD_MIN] = duration
    sign = P[P_STOP_SIGN + 2 * j]
    lost = y[Y_CLOSS] - W[W_C_LOSS0] + lost_extra
    return write_event(P, E, ne, W[W_C_T0], j, sign * W[W_C_SD_B], vn_a,
                       contact_lever(P) * y[Y_CIMP], lost, W[W_C_X], W[W_C_RESIDUAL], settled,
                       W[W_C_XD_B], y[Y_XD], W[W_C_SD_B], y[Y_SD], duration, W[W_C_FMAX],
                       W[W_C_DMAX])


@njit
def _rest_on_stop(P: np.ndarray, y: np.ndarray, W: np.ndarray, j: int) -> float:
    """Put the absorber on stop j at rest relative to it, momentum kept; return the loss."""
    pos = P[P_STOP_POS + 2 * j]
    before = kinetic_energy(P, y[Y_XD], y[Y_S], y[Y_SD]) + potential_energy(P, y[Y_X], y[Y_S])
    if int(W[W_MODE]) >= MODE_COMPLIANT:
        before += contact_elastic_energy(P, y[Y_S], j)
    xd_a, sd_a, _ = impact_velocities(P, y[Y_XD], pos, y[Y_SD], j, 0.0)
    y[Y_S] = pos
    y[Y_XD] = xd_a
    y[Y_SD] = sd_a
    lost = before - kinetic_energy(P, xd_a, pos, sd_a) - potential_energy(P, y[Y_X], pos)
    W[W_LOSS_IMPACT] += lost
    W[W_PEN_STOP] = -1.0
    begin_contact(W, j)
    return float(lost)


# -- ends and settling -------------------------------------------------------------------


@njit
def end_contact_at(P: np.ndarray, y: np.ndarray, W: np.ndarray, kind: int, t: float,
                   theta: float, E: np.ndarray, ne: int) -> int:
    """End the contact under way at t as ``kind`` says; write its record, return the count."""
    j = int(W[W_MODE]) - MODE_COMPLIANT
    sign = P[P_STOP_SIGN + 2 * j]
    if kind == END_SURFACE:
        pos = P[P_STOP_POS + 2 * j]
        y[Y_S] = pos
        vn = sign * y[Y_SD]
        an = normal_accel_free(P, y[Y_X], y[Y_XD], pos, y[Y_SD], j, theta)
        min_flight = MIN_FLIGHT_FRACTION * time_scale(P)
        if an < 0.0 and (vn <= 0.0 or 2.0 * vn <= -an * min_flight):
            # The rigid rule: a bounce this short is not resolved; the absorber rests.
            lost = _rest_on_stop(P, y, W, j)
            return _write_contact(P, y, W, E, ne, t, j, 0.0, lost, True)
        W[W_MODE] = MODE_FREE
        leave_stop(W, j, 1.0 if vn > 0.0 else 2.0)
        return _write_contact(P, y, W, E, ne, t, j, vn, 0.0, False)
    # The force lets go inside the stop: what the contact still stores is not given back.
    stored = contact_elastic_energy(P, y[Y_S], j)
    W[W_LOSS_IMPACT] += stored
    W[W_MODE] = MODE_FREE
    W[W_DEP_STOP] = -1.0
    W[W_PEN_STOP] = j
    return _write_contact(P, y, W, E, ne, t, j, sign * y[Y_SD], stored, False)


@njit
def end_inside(P: np.ndarray, y: np.ndarray, W: np.ndarray, kind: int) -> None:
    """End a flight inside a stop: it comes out (END_EXIT) or turns back in (END_REVERSAL)."""
    j = int(W[W_PEN_STOP])
    if kind == END_EXIT:
        y[Y_S] = P[P_STOP_POS + 2 * j]
        W[W_PEN_STOP] = -1.0
        leave_stop(W, j, 1.0 if P[P_STOP_SIGN + 2 * j] * y[Y_SD] > 0.0 else 2.0)
    else:
        _rest_on_stop(P, y, W, j)


@njit
def settle_if_at_rest(P: np.ndarray, y: np.ndarray, W: np.ndarray, t: float, theta: float,
                      E: np.ndarray, ne: int) -> int:
    """
    Settle the contact under way if it only rings about a load the stop carries.

    The load is the force the rigid stop would carry now (model.contact_force), F_s at the
    contact point, with the static penetration d_s = (F_s / k)^(1/n); the ringing is the
    energy of the motion about it, 1/2 m dd^2 + V(d) - V(d_s) - F_s (d - d_s) with
    V(d) = k d^(n+1) / (n + 1). It settles when that is below the energy of a bounce
    that the load would end within the shortest resolved flight t_min,
    1/2 m (F_s t_min / (2 m))^2. Returns the new event count.
    """
    j = int(W[W_MODE]) - MODE_COMPLIANT
    lever = contact_lever(P)
    load = contact_force(P, y[Y_X], y[Y_XD], j, theta) / lever
    if not load > 0.0:
        return ne
    m = P[P_CM]
    k = P[P_CK]
    n = P[P_CN]
    d = penetration(P, y[Y_S], j)
    dd = -lever * P[P_STOP_SIGN + 2 * j] * y[Y_SD]
    d_s = (load / k) ** (1.0 / n)
    stored = k * max(d, 0.0) ** (n + 1.0) / (n + 1.0)
    ringing = 0.5 * m * dd * dd + stored - k * d_s ** (n + 1.0) / (n + 1.0) - load * (d - d_s)
    t_min = MIN_FLIGHT_FRACTION * time_scale(P)
    bounce = 0.5 * m * (0.5 * load / m * t_min) ** 2
    if ringing > bounce:
        return ne
    lost = _rest_on_stop(P, y, W, j)
    return _write_contact(P, y, W, E, ne, t, j, 0.0, lost, True)

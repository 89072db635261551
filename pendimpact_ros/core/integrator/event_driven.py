"""
The event-driven driver, the default integrator: DOP853 steps between located events.

One pass of the loop in :func:`advance_event`:

1. a DOP853 step from the current state, its size under error control (dop853.py);
2. the continuous extension, built only when the step needs it: a stop within reach, a
   contact force to watch, a sample time, an extremum of x, the start of the window;
3. the first event on it (events.py): an impact, the earliest root of a gap polynomial
   (roots.py, which catches grazes), or the end of a contact phase, where its force
   turns tensile; with compliant stops (contact.py) the onset of a contact at the same
   root, its end, and the end of a flight inside a stop;
4. without an event, samples and accumulators over the step (outputs.py) and on to the
   next; with one, the step ends at the event, the impact law or the end of contact
   applies, and the next step starts there.

The driver returns at step boundaries only, when the target time is reached or an
output buffer is full, so a caller can drain the buffers and call again.
"""

from __future__ import annotations

import math

import numpy as np

from pendimpact_ros.core._jit import njit
from pendimpact_ros.core.integrator.contact import (
    contact_end, CONTACT_GROWTH_MAX, end_contact_at, end_inside, inside_end, meet_stop,
    settle_if_at_rest, track_contact,
)
from pendimpact_ros.core.integrator.dop853 import (
    control_step, dense, dense1, dense_prepare, NDENSE, try_step,
)
from pendimpact_ros.core.integrator.events import (
    end_contact, first_impact, gap, liftoff, note_event_time, stops_out_of_reach,
)
from pendimpact_ros.core.integrator.layout import (
    DONE, EVENTS_FULL, FAIL_EVENT_CASCADE, FAIL_NONFINITE, FAIL_STEP_UNDERFLOW, MODE_COMPLIANT,
    NY, SAMPLES_FULL, W_C_FRESH, W_DEP_STOP, W_FIXED_H, W_FSAL, W_H, W_MODE, W_NEXT_SAMPLE,
    W_PEN_STOP, W_SAMPLE_RATE, W_T, W_THETA, W_WIN_ACTIVE, W_WIN_START, Y_S, Y_X, Y_XD,
)
from pendimpact_ros.core.integrator.outputs import emit_samples, emit_samples_here, track
from pendimpact_ros.core.integrator.vector_field import wrap_phase
from pendimpact_ros.core.model import P_LAM2, P_OMEGA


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
        if mode >= MODE_COMPLIANT and W[W_H] > CONTACT_GROWTH_MAX * h:
            # Near its onset and its end a contact force k d^n is not smooth (d^n with
            # n = 1.5 has no second derivative at d = 0): a lucky error estimate there
            # must not let the step grow sixfold into a string of rejections.
            W[W_H] = CONTACT_GROWTH_MAX * h
        # The extension costs three more evaluations: build it only when the step
        # needs it (a stop within reach, a contact force to watch, a sample time, an
        # extremum of x, the start of the steady window).
        have_dense = False
        th_ev = -1.0
        j_ev = -1
        kind_ev = 0
        if mode < 0:
            if not stops_out_of_reach(P, y, y1, K, h, W):
                dense_prepare(P, mode, y, y1, K, h, theta0, W, ys, C)
                have_dense = True
                th_ev, j_ev = first_impact(P, y, C, W, gc)
                if W[W_PEN_STOP] >= 0.0:
                    th_in, kind_in = inside_end(P, y, C, W, gc)
                    if th_in >= 0.0 and (th_ev < 0.0 or th_in <= th_ev):
                        th_ev = th_in
                        j_ev = int(W[W_PEN_STOP])
                        kind_ev = kind_in
        elif mode >= MODE_COMPLIANT:
            dense_prepare(P, mode, y, y1, K, h, theta0, W, ys, C)
            have_dense = True
            j_ev = mode - MODE_COMPLIANT
            th_ev, kind_ev = contact_end(P, y, C, W, gc, j_ev)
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
            if mode >= MODE_COMPLIANT:
                track_contact(P, y, C, 1.0, mode - MODE_COMPLIANT, W)
            for i in range(NY):
                y[i] = y1[i]
            for i in range(NY):
                K[0, i] = K[12, i]
            W[W_T] = t1
            W[W_THETA] = wrap_phase(theta0 + om * h)
            W[W_DEP_STOP] = -1.0
            if mode >= MODE_COMPLIANT:
                W[W_C_FRESH] = 0.0
                ne = settle_if_at_rest(P, y, W, t1, W[W_THETA], E, ne)
                if int(W[W_MODE]) != mode:
                    W[W_FSAL] = 0.0
            continue
        # An event at theta th_ev: finish the step there.
        t_ev = t0 + th_ev * h
        ns = emit_samples(P, mode, y, C, t0, h, t_ev, theta0, W, S, ns, ys, dy)
        track(y, C, True, t0, h, th_ev, dense1(y, C, th_ev, Y_X), W, ys)
        if mode >= MODE_COMPLIANT:
            track_contact(P, y, C, th_ev, j_ev, W)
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
        if mode >= MODE_COMPLIANT:
            ne = end_contact_at(P, y, W, kind_ev, t_ev, theta_ev, E, ne)
        elif mode < 0 and kind_ev != 0:
            end_inside(P, y, W, kind_ev)
        elif mode < 0:
            ne = meet_stop(P, y, j_ev, residual, t_ev, theta_ev, W, E, ne)
        else:
            # The contact force turned tensile: leave the stop with g = g' = g'' = 0.
            end_contact(P, y, W, j_ev)
        if not (math.isfinite(y[Y_X]) and math.isfinite(y[Y_XD])):
            return FAIL_NONFINITE, ns, ne
    ns = emit_samples_here(P, y, W, S, ns, dy)
    return DONE, ns, ne

"""
The stroboscopic map and its Jacobian, the monodromy matrix.

The stroboscopic map P takes the state z = (x, dx/dt, s, ds/dt) at excitation phase 0
to the state N excitation periods later. The simulator gives P(z) and every impact on
the way (time, stop, velocities before and after); this module follows the same motion
segment by segment and multiplies the state-transition matrices of the smooth segments
with the saltation matrix of every impact (:mod:`pendimpact_ros.analysis.variational`):

    M = Phi_k S_k ... Phi_1 S_1 Phi_0

A segment on which the absorber rests on a stop (persistent contact) is constrained to
s = b, ds/dt = 0: its Phi has zero rows for s and ds/dt, so M loses rank and the orbit
has zero multipliers. The contact ends where the contact force turns tensile; there the
free and the constrained vector fields coincide, so that switch has the identity as its
saltation matrix.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import numpy.typing as npt
from pendimpact_ros.analysis import variational as var
from pendimpact_ros.core import model
from pendimpact_ros.core.errors import AnalysisError
from pendimpact_ros.core.params import Params
from pendimpact_ros.core.records import ImpactEvents
from pendimpact_ros.core.simulator import Simulator
from scipy.optimize import brentq

FloatArray = npt.NDArray[np.float64]

# Contact forces are bracketed on this many points per excitation period before the
# lift-off is refined (the force is a smooth function of a linear motion).
_LIFTOFF_SCAN = 64

# The projection onto the constraint s = b, ds/dt = 0 of a contact phase.
_CONTACT_PROJECTION = np.diag([1.0, 1.0, 0.0, 0.0])


@dataclasses.dataclass(frozen=True)
class Passage:
    """
    One pass of the stroboscopic map and its linearisation.

    Attributes
    ----------
    start, end : shape (4,)
        State at phase 0, and N periods later.
    monodromy : shape (4, 4)
        d end / d start, with the saltation matrix of every impact.
    impacts
        The impacts on the way, times relative to the start [s].
    contact_phases
        Segments on which the absorber rested on a stop.

    """

    start: FloatArray
    end: FloatArray
    monodromy: FloatArray
    impacts: ImpactEvents
    contact_phases: int


def admissible(params: Params, z: npt.ArrayLike) -> FloatArray:
    """
    Return z with the absorber coordinate moved into its stops (by round-off, typically).

    A Newton step may put s a hair beyond a stop; the simulator refuses such a start.
    """
    state = np.array(z, dtype=float)
    kind = params.absorber_type
    if kind == 'none':
        state[2:] = 0.0
    elif kind == 'single':
        state[2] = min(max(state[2], 0.0), 2.0 * math.pi)
    else:
        limit = float(params['absorber.clearance_angle'] if kind == 'double'
                      else params['absorber.gap'])
        state[2] = min(max(state[2], -limit), limit)
    return state


def period_of(sim: Simulator) -> float:
    """Return the excitation period 2 pi / Omega now in force [s]."""
    return 2.0 * math.pi / sim.excitation[1]


def _state_tuple(z: npt.ArrayLike) -> tuple[float, ...]:
    return tuple(float(v) for v in np.asarray(z, dtype=float))


def strobe(sim: Simulator, z: npt.ArrayLike, periods: int) -> FloatArray:
    """Return P^periods(z): the state ``periods`` excitation periods after z at phase 0."""
    sim.reset(_state_tuple(z))
    sim.advance_to(sim.t + periods * period_of(sim))
    return np.array(sim.state)


def passage(sim: Simulator, z: npt.ArrayLike, periods: int) -> Passage:
    """
    Run ``periods`` excitation periods from z at phase 0 and linearise the map.

    Parameters
    ----------
    sim
        A simulator of the parameters; it is reset to z (phase 0).
    z : shape (4,)
        An admissible start (see :func:`admissible`).
    periods
        N >= 1.

    Raises
    ------
    AnalysisError
        If the contact phases cannot be followed (a lift-off the simulator saw and
        this linearisation does not find).

    """
    sim.reset(_state_tuple(z))
    start = np.array(sim.state)
    mode = sim.in_contact
    t0 = sim.t
    duration = periods * period_of(sim)
    output = sim.advance_to(t0 + duration)
    end = np.array(sim.state)
    events = output.impacts.data.copy()
    events[:, 0] -= t0
    impacts = ImpactEvents(events)
    P = model.pack(sim.params)
    om = float(P[model.P_OMEGA])
    Phi = np.eye(4)
    tau = 0.0
    state = start.copy()
    contact_phases = 0
    if mode is not None:
        Phi = _CONTACT_PROJECTION.copy()
        contact_phases += 1
    for event in impacts:
        segment, state, mode = _smooth(P, state, mode, tau, event.t, must_leave=True)
        Phi = segment @ Phi
        before = np.array([event.x, event.xd_before, event.s, event.sd_before])
        after = np.array([event.x, event.xd_after, event.s, event.sd_after])
        Phi = var.impact_saltation(P, om * event.t, before, after,
                                   contact_after=event.contact_begins) @ Phi
        state = after
        tau = event.t
        mode = event.stop_index if event.contact_begins else None
        contact_phases += int(event.contact_begins)
    segment, state, mode = _smooth(P, state, mode, tau, duration, must_leave=False)
    Phi = segment @ Phi
    if mode != sim.in_contact:
        raise AnalysisError(
            f'the linearisation lost the contact mode at the end of the period (it has '
            f'{mode}, the simulator {sim.in_contact}): a touch without impact?')
    return Passage(start=start, end=end, monodromy=Phi, impacts=impacts,
                   contact_phases=contact_phases)


def _smooth(P: npt.NDArray[np.float64], state: FloatArray, mode: int | None, tau_a: float,
            tau_b: float, *, must_leave: bool) -> tuple[FloatArray, FloatArray, int | None]:
    """
    Follow the motion from tau_a to tau_b without impacts: Phi, the end state, the mode.

    In contact, the absorber may leave its stop on the way (``must_leave``: an impact
    follows, so it must).
    """
    Phi = np.eye(4)
    om = float(P[model.P_OMEGA])
    if mode is not None:
        liftoff, state_lo, Phi_c = _contact(P, state, mode, tau_a, tau_b)
        Phi = _CONTACT_PROJECTION @ Phi_c
        if liftoff is None:
            if must_leave:
                raise AnalysisError(
                    f'no lift-off found before the impact at t = {tau_b:.9g} s after '
                    'the start of the period')
            return Phi, state_lo, mode
        state = state_lo
        tau_a = liftoff
        mode = None
    duration = tau_b - tau_a
    if var.is_linear_in_flight(P):
        G = var.linear_generator(P, contact=False)
        state, Phi_f = var.linear_stm(G, duration, var.augment(state, om * tau_a))
    else:
        state, Phi_f = var.pendulum_stm(P, state, om * tau_a, duration)
    return Phi_f @ Phi, state, mode


def _contact(P: FloatArray, state: FloatArray, j: int, tau_a: float,
             tau_b: float) -> tuple[float | None, FloatArray, FloatArray]:
    """
    Follow a contact phase on stop j from tau_a: lift-off time (None: not before tau_b).

    Returns the lift-off time, the state there (or at tau_b) and Phi of the phase.
    """
    om = float(P[model.P_OMEGA])
    G = var.linear_generator(P, contact=True)
    u = var.augment(state, om * tau_a)
    u[2] = P[model.P_STOP_POS + 2 * j]
    u[3] = 0.0

    def force(du: float, u0: FloatArray, tau0: float) -> float:
        ud = var.expm(G * du) @ u0 if du > 0.0 else u0
        return float(model.contact_force(P, ud[0], ud[1], j, om * (tau0 + du)))

    span = tau_b - tau_a
    liftoff: float | None = None
    if span > 0.0 and force(0.0, u, tau_a) < 0.0:
        liftoff = tau_a
    elif span > 0.0:
        steps = max(1, math.ceil(span * om / (2.0 * math.pi) * _LIFTOFF_SCAN))
        h = span / steps
        E = var.expm(G * h)
        uk = u
        for k in range(steps):
            un = E @ uk
            tk = tau_a + k * h
            if model.contact_force(P, un[0], un[1], j, om * (tk + h)) < 0.0:
                du = brentq(force, 0.0, h, args=(uk, tk), xtol=1e-15, rtol=1e-15)
                liftoff = tk + du
                break
            uk = un
    end = liftoff if liftoff is not None else tau_b
    E = var.expm(G * (end - tau_a))
    u_end = E @ u
    return liftoff, u_end[:4].copy(), E[:4, :4].copy()

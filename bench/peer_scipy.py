"""
Independent scipy peer of the impact vibration absorber model (docs/physics.md).

This is a second implementation of the project's physics, written apart from the
package's own engine and sharing no code with it. It has two jobs: a speed peer for
benchmarks (how fast a carefully used ``scipy.integrate.solve_ivp`` does the same
runs) and a cross-check of the engine's numbers.

The model, per unit main mass m1 (SI parameters, p0 = P0 / m1), coordinates
q = (x, s) with s the pendulum angle phi (rad) or the impactor's relative
displacement y (m):

- pendulum: M(phi) = [[1 + mu, mu l cos phi], [mu l cos phi, mu l^2]], l = g / omega^2,
  Q = [-lambda^2 x - b x' + p0 sin(Omega t) + mu l phi'^2 sin phi, -mu g l sin phi];
- classical: M = [[1 + mu, mu], [mu, mu]], Q = [-lambda^2 x - b x' + p0 sin(Omega t), 0];
- none: the bare structure, x'' = -lambda^2 x - b x' + p0 sin(Omega t).

Stops are gap functions g(q) >= 0 with w = grad g = (0, sigma): single g = phi;
double g = alpha + phi, alpha - phi; classical g = c + y, c - y. An impact is
Newton's law in generalized coordinates, q'+ = q'- - (1 + r)(w.q'-) M^-1 w / (w' M^-1 w).

Integration is event driven: every free flight, every contact phase and the bare
structure are one ``solve_ivp(method='DOP853')`` call with terminal events, with no
``max_step``. How the two traps of event location are handled (a flight starting on
its stop; a grazing dip inside one step) is explained at ``_Peer._free_events``,
``_Peer._graze_cut`` and ``_Peer._segment_hop``; how persistent contact is entered
and left at ``_Peer._settle`` and ``_Peer._segment_contact``. The two energy
integrals ride along as states 5 and 6 of the free flight (so they enter the error
norm with the same tolerances).
"""

from __future__ import annotations

import argparse
import math
import time
from typing import Callable, NamedTuple, Sequence

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

# Persistent contact is entered when the bounce sequence would end (accumulate)
# within this time, s; the paper's scale of motion is seconds, so this is far below
# anything the metrics can see.
ZENO_TIME = 1e-6
# ... or when the next single flight is shorter than this, s (needed for r near 1,
# where the accumulation time is long but each flight is tiny).
FLIGHT_TIME = 1e-9
# A bounce whose predicted flight 2 v+ / |a_n| is shorter than this fraction of the
# shortest natural or forcing period is a hop: short enough for a step to hold the
# whole hop and what follows it (see ``_Peer._segment_hop``).
HOP_FRACTION = 0.1
# A hop is watched with the polynomial check over this many predicted flights.
HOP_WINDOW = 3.0

# Columns of the ``impact_log`` array returned by ``simulate_peer``.
IMPACT_FIELDS = (
    't',            # s, simulated time of the impact
    'stop',         # -1 lower/left, +1 upper/right, 0 the single stop
    'v_before',     # m/s, normal relative speed at the contact point (< 0: closing)
    'v_after',      # m/s, the same after the impact (>= 0)
    'impulse',      # N s, contact impulse at the contact point
    'energy_lost',  # J
    'x',            # m, main-mass displacement
    's',            # rad or m, absorber coordinate (at the stop)
    'xd_before',    # m/s, main-mass velocity before
    'sd_before',    # rad/s or m/s, absorber velocity before
    'xd_after',     # m/s
    'sd_after',     # rad/s or m/s
    'kind',         # 0 a Newton impact, 1 the r = 0 closure that starts a contact phase
)

ABSORBERS = ('none', 'single', 'double', 'classical')

_EPS = float(np.finfo(float).eps)

_Event = Callable[[float, np.ndarray], float]


class _Stop(NamedTuple):
    """One stop: gap g = sigma * (s - pos) >= 0."""

    label: int      # -1 lower/left, +1 upper/right, 0 single
    sigma: float    # +1 or -1: the sign of dg/ds
    pos: float      # rad or m, the value of s at the stop


def _event(fun: _Event, terminal: bool, direction: float) -> _Event:
    """Attach the attributes ``solve_ivp`` reads from an event function."""
    fun.terminal = terminal
    fun.direction = direction
    return fun


def _x_turn(t: float, y: np.ndarray) -> float:
    # Zeros of x' are the extrema of x between impacts (x' is y[1] in every layout):
    # a_max and a_ss are taken there, not at step points.
    return y[1]


_event(_x_turn, False, 0.0)


class _Peer:
    """One run of the model: constants, right-hand sides, events and the phase loop."""

    def __init__(self, absorber: str, mass: float, natural_frequency: float,
                 damping: float, amplitude: float, frequency: float, mass_ratio: float,
                 restitution: float, pendulum_frequency: float, clearance_angle: float,
                 gap: float, gravity: float, duration: float, steady_periods: int,
                 rtol: float, atol: float, initial: Sequence[float],
                 sample_times: Sequence[float] | None) -> None:
        if absorber not in ABSORBERS:
            raise ValueError(f'absorber must be one of {ABSORBERS}, not {absorber!r}')
        if not 0.0 <= restitution <= 1.0:
            raise ValueError('restitution must be in [0, 1]')
        if frequency <= 0.0 or duration <= 0.0 or mass <= 0.0:
            raise ValueError('frequency, duration and mass must be positive')
        self.kind = absorber
        self.m1 = mass
        self.lam2 = natural_frequency ** 2
        self.b = damping
        self.p0 = amplitude / mass
        self.om = frequency
        self.mu = mass_ratio
        self.r = restitution
        self.g = gravity
        self.T = float(duration)
        self.rtol = rtol
        self.atol = atol
        self.pend = absorber in ('single', 'double')
        if absorber != 'none' and mass_ratio <= 0.0:
            raise ValueError('mass_ratio must be positive with an absorber')
        if self.pend and pendulum_frequency <= 0.0:
            raise ValueError('pendulum_frequency must be positive')
        self.arm = gravity / pendulum_frequency ** 2 if self.pend else 1.0
        # Mass matrix entries that do not depend on s; m12 does for the pendulum.
        mu = self.mu
        self.m11 = 1.0 + mu if absorber != 'none' else 1.0
        self.m22 = mu * self.arm ** 2 if self.pend else mu
        if absorber == 'single':
            self.stops = (_Stop(0, 1.0, 0.0),)
        elif absorber == 'double':
            if clearance_angle <= 0.0:
                raise ValueError('clearance_angle must be positive')
            self.stops = (_Stop(-1, 1.0, -clearance_angle), _Stop(1, -1.0, clearance_angle))
        elif absorber == 'classical':
            if gap <= 0.0:
                raise ValueError('gap must be positive')
            self.stops = (_Stop(-1, 1.0, -gap), _Stop(1, -1.0, gap))
        else:
            self.stops = ()
        # Free normal acceleration while resting on stop i (s' = 0):
        # a_n = A_i + B_i * q1 with q1 = p0 sin(Omega t) - lambda^2 x - b x'.
        self.an_coef = tuple(self._an_coefficients(st) for st in self.stops)
        period = 2.0 * math.pi / frequency
        self.t_w = self.T - steady_periods * period
        if steady_periods <= 0 or self.t_w < 0.0:
            raise ValueError('steady_periods must be positive and fit in the duration')
        self.n_per = steady_periods
        rates = [frequency, natural_frequency] + ([pendulum_frequency] if self.pend else [])
        self.t_hop = HOP_FRACTION * 2.0 * math.pi / max(rates)
        self.y0 = [float(v) for v in initial]
        if len(self.y0) != 4:
            raise ValueError('initial must be (x, xd, s, sd)')
        if sample_times is None:
            self.samples = np.empty(0)
        else:
            self.samples = np.asarray(sample_times, dtype=float)
            if (self.samples.ndim != 1 or np.any(np.diff(self.samples) <= 0.0)
                    or np.any(self.samples < 0.0) or np.any(self.samples > self.T)):
                raise ValueError('sample_times must be increasing and within [0, duration]')
        self.rhs_free = self._make_rhs_free()
        self.rhs_rest = self._make_rhs_rest()

    # ----------------------------------------------------------------- dynamics

    def _make_rhs_free(self) -> Callable[[float, np.ndarray], list]:
        """
        Build f(t, y) for the free 2-DOF motion, y = (x, xd, s, sd, E_damp, W_in).

        The last two components integrate b xd^2 and p0 sin(Omega t) xd (J/kg): the
        damping loss and the input work, for the energy metrics and the balance.
        """
        lam2, b, p0, om, mu, g, arm = (self.lam2, self.b, self.p0, self.om, self.mu,
                                       self.g, self.arm)
        sin, cos = math.sin, math.cos
        if self.pend:
            mul, mug, opg = mu * arm, mu * g, (1.0 + mu) * g

            def rhs(t: float, y: np.ndarray) -> list:
                # Python floats and math.* beat numpy scalars by far at this size;
                # solve_ivp turns the returned list into a fresh array (it keeps a
                # reference to f, so returning a reused buffer would be wrong).
                x, v, p, w, _, _ = y.tolist()
                sp = sin(p)
                cp = cos(p)
                f = p0 * sin(om * t)
                q1 = f - lam2 * x - b * v + mul * w * w * sp
                # M^-1 Q in closed form; det M = mu l^2 (1 + mu sin^2 phi).
                d = 1.0 + mu * sp * sp
                return [v, (q1 + mug * sp * cp) / d, w, -(opg * sp + cp * q1) / (arm * d),
                        b * v * v, f * v]
        else:
            def rhs(t: float, y: np.ndarray) -> list:
                x, v, _, w, _, _ = y.tolist()
                f = p0 * sin(om * t)
                q1 = f - lam2 * x - b * v
                # Classical absorber in flight (eq. 8): x'' = q1, y'' = -x''.
                return [v, q1, w, -q1, b * v * v, f * v]
        return rhs

    def _make_rhs_rest(self) -> Callable[[float, np.ndarray], list]:
        """
        Build f(t, y) for the absorber held at a stop (or absent), y = (x, xd, E, W).

        With s fixed and s' = 0 the constraint force drops out of the first row:
        M11 x'' = Q1, where the phi'^2 term of Q1 vanishes.
        """
        lam2, b, p0, om = self.lam2, self.b, self.p0, self.om
        inv_m11 = 1.0 / self.m11
        sin = math.sin

        def rhs(t: float, y: np.ndarray) -> list:
            x, v, _, _ = y.tolist()
            f = p0 * sin(om * t)
            return [v, (f - lam2 * x - b * v) * inv_m11, b * v * v, f * v]
        return rhs

    def _an_coefficients(self, st: _Stop) -> tuple[float, float]:
        """Return (A, B) such that a_n = A + B q1 at rest on the stop, 1/s^2 or m/s^2."""
        if not self.pend:
            return 0.0, -st.sigma
        sp, cp = math.sin(st.pos), math.cos(st.pos)
        ld = self.arm * (1.0 + self.mu * sp * sp)
        return (-st.sigma * (1.0 + self.mu) * self.g * sp / ld, -st.sigma * cp / ld)

    def _q1(self, t: float, x: float, v: float) -> float:
        return self.p0 * math.sin(self.om * t) - self.lam2 * x - self.b * v

    def _normal_accel(self, t: float, y: Sequence[float], i: int) -> float:
        """Free normal acceleration g'' of stop i at the full state y (s may move)."""
        self.n_extra += 1
        return self.stops[i].sigma * self.rhs_free(t, np.asarray(y))[3]

    def _normal_jerk_at_rest(self, t: float, y: Sequence[float], i: int) -> float:
        """
        Rate of change of a_n at rest on stop i where a_n = 0 (no contact force).

        There x'' is the same free or constrained, q1' = p0 Omega cos(Omega t)
        - lambda^2 x' - b x'', and only q1 varies in a_n = A + B q1.
        """
        x, v = y[0], y[1]
        acc = self._q1(t, x, v) / self.m11
        dq1 = self.p0 * self.om * math.cos(self.om * t) - self.lam2 * v - self.b * acc
        return self.an_coef[i][1] * dq1

    def _turn_phase(self, t: float, y: Sequence[float]) -> tuple:
        """
        Phase of a free flight starting at a turning point s' = 0 off the stops.

        The turning-point event is shifted by the order of the first nonzero
        derivative of s' at t0 (s'' or, at a start from rest with no force yet, the
        third derivative: d/dt of the free s'' with s' = 0), so it has no root at t0.
        """
        self.n_extra += 1
        f = self.rhs_free(t, np.asarray(y, dtype=float))
        if f[3] != 0.0:
            return ('free', -1, 0, 0.0, 1, f[3])
        dq1 = self.p0 * self.om * math.cos(self.om * t) - self.lam2 * y[1] - self.b * f[1]
        if self.pend:
            sp = math.sin(y[2])
            jerk = -math.cos(y[2]) * dq1 / (self.arm * (1.0 + self.mu * sp * sp))
        else:
            jerk = -dq1
        if jerk != 0.0:
            return ('free', -1, 0, 0.0, 2, 0.5 * jerk)
        # Nothing moves yet (no force, at rest): any sign; the event then fires at
        # a step end, not at t0.
        return ('free', -1, 0, 0.0, 3, 1.0)

    def _m12(self, s: float) -> float:
        return self.mu * self.arm * math.cos(s) if self.pend else self.mu

    def energy(self, y: Sequence[float]) -> float:
        """Return the mechanical energy T + V of a full state, J (times m1)."""
        x, v, s, w = y[0], y[1], y[2], y[3]
        e = 0.5 * self.lam2 * x * x
        if self.kind == 'none':
            return self.m1 * (e + 0.5 * v * v)
        e += 0.5 * self.m11 * v * v + self._m12(s) * v * w + 0.5 * self.m22 * w * w
        if self.pend:
            e += self.mu * self.g * self.arm * (1.0 - math.cos(s))
        return self.m1 * e

    # ------------------------------------------------------------------ impacts

    def _impact(self, t: float, y: list, i: int, r: float, kind: int) -> None:
        """
        Apply Newton's law with restitution r on stop i to y in place; log it.

        With w = (0, sigma): s'+ = -r s'-, and x' takes the momentum,
        x'+ = x'- + (1 + r) s'- M12 / M11; the loss is
        (1 - r^2)/2 (w.q'-)^2 / (w' M^-1 w) with 1 / (w' M^-1 w) = det M / M11.
        """
        st = self.stops[i]
        v0, w0 = y[1], y[3]
        m12 = self._m12(st.pos)
        eff = (self.m11 * self.m22 - m12 * m12) / self.m11
        vn = st.sigma * w0
        y[3] = -r * w0
        y[1] = v0 + (1.0 + r) * w0 * m12 / self.m11
        lost = 0.5 * (1.0 - r * r) * vn * vn * eff * self.m1
        # Generalized impulse (1 + r)|vn| eff is a moment for the pendulum: / l.
        impulse = (1.0 + r) * abs(vn) * eff / self.arm * self.m1
        self.impact_loss += lost
        if t >= self.t_w:
            self.impact_loss_w += lost
        if kind == 0:
            self.n_impacts += 1
            speed = abs(vn) * self.arm
            self.speed_max = max(self.speed_max, speed)
            if t >= self.t_w:
                self.n_impacts_w += 1
                self.speed_max_w = max(self.speed_max_w, speed)
        else:
            self.n_contacts += 1
        self.log.append((t, st.label, vn * self.arm, st.sigma * y[3] * self.arm, impulse, lost,
                         y[0], y[2], v0, w0, y[1], y[3], kind))

    def _settle(self, t: float, y: list, i: int) -> tuple:
        """
        Resolve a state that has just reached (or starts on) stop i.

        Returns the next phase: ('contact', i) or ('free', i, k, lim_g, kv, lim_v),
        where the flight leaves stop i with a gap g ~ (t - t0)^k and s' ~ (t - t0)^kv;
        lim_* are the limits at t0 of the shifted event functions (``_free_events``).

        Persistent contact: after the impact the bounce sequence on this stop would
        have post-impact speeds v+ r^n and flights 2 v+ r^n / |a_n|, summing to
        2 v+ / (|a_n| (1 - r)). When that (or one flight) is below ZENO_TIME
        (FLIGHT_TIME) and a_n < 0, the remaining normal velocity is removed by an
        r = 0 impact (its energy counted as impact loss) and the absorber is held at
        the stop. A state at rest on the stop is in contact if a_n < 0, or if a_n = 0
        and a_n is decreasing: the paper's default case starts so, at rest with
        a_n = 0 at t = 0 and p0 sin(Omega t) growing, which presses the pendulum
        onto its stop at once.
        """
        st = self.stops[i]
        y[2] = st.pos  # the located root is exact to round-off; remove that residue
        if st.sigma * y[3] < 0.0:
            self._impact(t, y, i, self.r, 0)
        vn = st.sigma * y[3]
        an = self._normal_accel(t, y, i)
        if an < 0.0:
            if (vn == 0.0 or 2.0 * vn <= -an * FLIGHT_TIME
                    or 2.0 * vn <= -an * (1.0 - self.r) * ZENO_TIME):
                if vn > 0.0:
                    self._impact(t, y, i, 0.0, 1)
                else:
                    self.n_contacts += 1
                return ('contact', i)
        if vn > 0.0:
            if an < 0.0 and 2.0 * vn < -an * self.t_hop:
                return ('hop', i, vn, 2.0 * vn / -an)
            return ('free', i, 1, vn, 0, 0.0)
        if an > 0.0:
            return ('free', i, 2, 0.5 * an, 1, st.sigma * an)
        jerk = self._normal_jerk_at_rest(t, y, i)
        if jerk > 0.0:
            return ('free', i, 3, jerk / 6.0, 2, st.sigma * jerk * 0.5)
        self.n_contacts += 1
        return ('contact', i)

    # ------------------------------------------------------------------- events

    def _free_events(self, t0: float, dep: int, k: int, lim_g: float, kv: int,
                     lim_v: float) -> list:
        """
        Events of a free flight that starts at t0, leaving stop dep (-1: none).

        Gap events are terminal with direction -1 (closing). The stop the flight
        leaves has g = 0 at t0, so a plain g would either be re-found at t0 (brentq
        returns an end point where the function is exactly 0) or, if the flight is
        shorter than the first step, be found at t0 instead of at the return. That
        stop is watched through h = g / (t - t0)^k instead, k = 1 after a bounce
        (g ~ v+ (t - t0)), 2 leaving from rest with a_n > 0, 3 after a contact phase
        ends at a_n = 0; h(t0) is set to its limit, which is > 0, and h has the same
        sign as g for t > t0. So h has no root at t0, and its first sign change is
        the return, even inside the first step.

        Grazing (trap 2): g can dip below 0 and come back inside one step with no
        sign change at the step ends. Every turning point s' = 0 (the top of a hop,
        the bottom of a dip) is therefore a terminal event too: the flight is cut
        there and restarted, so within one segment s is monotone (unless one step
        holds two turning points) and each gap changes sign at most once; at a
        turning point beyond a stop, ``_graze_cut`` finds the crossing. Where s' = 0
        at t0 (lift-off, or a restart at a turning point) that event is shifted the
        same way, s' / (t - t0)^kv, with its nonzero limit at t0.
        """
        events = []
        for i, st in enumerate(self.stops):
            sig, pos = st.sigma, st.pos
            if i == dep:
                def gap(t: float, y: np.ndarray, sig: float = sig, pos: float = pos,
                        k: int = k, lim: float = lim_g) -> float:
                    dt = t - t0
                    if dt <= 0.0:
                        return lim
                    return sig * (y[2] - pos) / dt ** k
            else:
                def gap(t: float, y: np.ndarray, sig: float = sig,
                        pos: float = pos) -> float:
                    return sig * (y[2] - pos)
            events.append(_event(gap, True, -1.0))
        if kv:
            def turn(t: float, y: np.ndarray) -> float:
                dt = t - t0
                if dt <= 0.0:
                    return lim_v
                return y[3] / dt ** kv
        else:
            def turn(t: float, y: np.ndarray) -> float:
                return y[3]
        events.append(_event(turn, True, 0.0))
        events.append(_x_turn)
        return events

    def _graze_cut(self, t0: float, tm: float, ym: np.ndarray, i: int,
                   gap: _Event) -> tuple[float, list]:
        """
        Locate the crossing of stop i before the turning point (tm, ym) beyond it.

        The absorber went through the stop and turned inside one step. Integrate
        backwards from the turning point (the model is smooth there) towards t0
        with the same gap function as forwards, upward in the backward sense. It is
        positive at t0 (a plain gap of the stop left at t0 is 0 there, which the
        backward search would meet as trap (1) again), negative at tm and, s being
        monotone in between, changes sign once: at the crossing.
        """
        def back_gap(t: float, y: np.ndarray) -> float:
            return gap(t, y)
        back = solve_ivp(self.rhs_free, (tm, t0), ym, method='DOP853', rtol=self.rtol,
                         atol=self.atol, events=[_event(back_gap, True, 1.0)])
        self.n_rhs += back.nfev
        if back.status != 1:
            raise RuntimeError(f'grazing crossing of stop {i} not found before t={tm}')
        self.n_grazes += 1
        return float(back.t_events[0][0]), back.y_events[0][0].tolist()

    # --------------------------------------------------------------- bookkeeping

    def _note_x(self, t: float, x: float) -> None:
        if x > self.x_hi:
            self.x_hi = x
        if x < self.x_lo:
            self.x_lo = x
        if t >= self.t_w:
            if x > self.xw_hi:
                self.xw_hi = x
            if x < self.xw_lo:
                self.xw_lo = x

    def _t_eval(self, t0: float, t_hi: float) -> list:
        # Only the window start and the end: solve_ivp then stores nothing else
        # and builds the interpolant only in those steps. (Samples, when asked
        # for, come from the dense output instead.)
        return [self.t_w, t_hi] if t0 < self.t_w < t_hi else [t_hi]

    def _commit(self, sol, t_end: float, full: Callable[[np.ndarray], list]) -> None:
        """Take a segment's x extrema and t_eval points up to t_end (later ones are redone)."""
        for tx, yx in zip(sol.t_events[-1], sol.y_events[-1]):
            if tx <= t_end:
                self._note_x(tx, yx[0])
        for j, tt in enumerate(sol.t):
            if tt == self.t_w and self.y_w is None and tt <= t_end:
                self.y_w = full(sol.y[:, j])
        if self.samples.size:
            k = int(np.searchsorted(self.samples, t_end, side='right'))
            if k > self.i_s:
                ts = self.samples[self.i_s:k]
                ys = sol.sol(ts)
                for j, tt in enumerate(ts):
                    yy = full(ys[:, j])
                    self.out_s.append((tt, yy[0], yy[1], yy[2], yy[3]))
                self.i_s = k

    # ----------------------------------------------------------------- the run

    def run(self) -> dict:
        """Integrate from the initial state to the duration; return the metrics."""
        wall0 = time.perf_counter()
        self.n_rhs = 0
        self.n_extra = 0
        self.n_impacts = self.n_impacts_w = self.n_contacts = self.n_grazes = 0
        self.n_segments = 0
        self.speed_max = self.speed_max_w = 0.0
        self.impact_loss = self.impact_loss_w = 0.0
        self.x_hi = self.xw_hi = -math.inf
        self.x_lo = self.xw_lo = math.inf
        self.log: list[tuple] = []
        self.out_s: list[tuple] = []
        self.i_s = 0
        self.y_w: list | None = None
        t = 0.0
        y = self.y0 + [0.0, 0.0]
        if self.kind == 'none':
            y[2] = y[3] = 0.0
        e0 = self.energy(y)
        self._note_x(t, y[0])
        if self.t_w == 0.0:
            self.y_w = list(y)
        if self.samples.size and self.samples[0] == 0.0:
            self.out_s.append((0.0, y[0], y[1], y[2], y[3]))
            self.i_s = 1
        phase: tuple = ('free', -1, 0, 0.0, 0, 0.0)
        if self.stops and y[3] == 0.0:
            phase = self._turn_phase(t, y)
        for i, st in enumerate(self.stops):
            gi = st.sigma * (y[2] - st.pos)
            if gi < 0.0:
                raise ValueError(f'initial state is beyond stop {st.label}')
            if gi == 0.0:
                phase = self._settle(t, y, i)
        tol_t = 1e-14 * max(1.0, self.T)
        stuck = 0
        while t < self.T:
            self.n_segments += 1
            t_start = t
            if self.kind == 'none':
                t, y = self._segment_none(t, y)
            elif phase[0] == 'contact':
                t, y, phase = self._segment_contact(t, y, phase[1])
            elif phase[0] == 'hop':
                t, y, phase = self._segment_hop(t, y, *phase[1:])
            else:
                t, y, phase = self._segment_free(t, y, phase)
            # A phase that ends where it began more than a few times in a row would
            # loop for ever; it never happens in a consistent model.
            stuck = stuck + 1 if t - t_start <= tol_t else 0
            if stuck > 50:
                raise RuntimeError(f'no progress at t={t}: phase {phase}')
        self._note_x(t, y[0])
        if self.y_w is None:
            raise RuntimeError('window start state not recorded')
        m1, n = self.m1, self.n_per
        out = {
            'a_max': max(self.x_hi, -self.x_lo),
            'a_ss': 0.5 * (self.xw_hi - self.xw_lo),
            'impacts_per_period': self.n_impacts_w / n,
            'impact_speed_max': self.speed_max,
            'impact_speed_max_ss': self.speed_max_w,
            'damping_loss_per_period': m1 * (y[4] - self.y_w[4]) / n,
            'impact_loss_per_period': self.impact_loss_w / n,
            'impacts': self.n_impacts,
            'contacts': self.n_contacts,
            'grazes': self.n_grazes,
            'work_in': m1 * y[5],
            'damping_loss': m1 * y[4],
            'impact_loss': self.impact_loss,
            'energy_initial': e0,
            'energy_final': self.energy(y),
            'final_state': tuple(y[:4]),
            'n_rhs': self.n_rhs + self.n_extra,
            'n_segments': self.n_segments,
            'impact_log': np.array(self.log, dtype=float).reshape(-1, len(IMPACT_FIELDS)),
            'duration': self.T,
            'wall_s': time.perf_counter() - wall0,
        }
        if self.samples.size:
            out['samples'] = np.array(self.out_s, dtype=float).reshape(-1, 5)
        return out

    def _solve(self, fun: Callable, t0: float, y0: list, events: list,
               t_hi: float | None = None, dense: bool = False):
        t_hi = self.T if t_hi is None else t_hi
        sol = solve_ivp(fun, (t0, t_hi), y0, method='DOP853', rtol=self.rtol,
                        atol=self.atol, events=events, t_eval=self._t_eval(t0, t_hi),
                        dense_output=dense or self.samples.size > 0)
        if sol.status < 0:
            raise RuntimeError(f'solve_ivp failed at t={t0}: {sol.message}')
        self.n_rhs += sol.nfev
        return sol

    def _segment_none(self, t: float, y: list) -> tuple[float, list]:
        """Integrate the bare structure to the end in one call."""
        def full(z: np.ndarray) -> list:
            return [z[0], z[1], 0.0, 0.0, z[2], z[3]]
        sol = self._solve(self.rhs_rest, t, [y[0], y[1], y[4], y[5]], [_x_turn])
        self._commit(sol, self.T, full)
        return self.T, full(sol.y[:, -1])

    def _segment_contact(self, t: float, y: list, i: int) -> tuple[float, list, tuple]:
        """
        Hold the absorber on stop i until the contact force turns tensile.

        The force is compressive while the free normal acceleration a_n <= 0, so
        contact ends where a_n crosses zero upward: a terminal event, direction +1.
        At entry a_n <= 0; a_n = 0 at t0 (the paper's start) moving down is no
        upward crossing for solve_ivp, so it is not re-found at t0.
        """
        st = self.stops[i]
        pos = st.pos
        a_c, b_c = self.an_coef[i]
        p0, om, lam2, b = self.p0, self.om, self.lam2, self.b
        sin = math.sin

        def lift(tt: float, z: np.ndarray) -> float:
            return a_c + b_c * (p0 * sin(om * tt) - lam2 * z[0] - b * z[1])

        def full(z: np.ndarray) -> list:
            return [z[0], z[1], pos, 0.0, z[2], z[3]]
        sol = self._solve(self.rhs_rest, t, [y[0], y[1], y[4], y[5]],
                          [_event(lift, True, 1.0), _x_turn])
        if sol.status == 1:
            t_end = float(sol.t_events[0][0])
            y_end = full(sol.y_events[0][0])
        else:
            t_end, y_end = self.T, full(sol.y[:, -1])
        self._commit(sol, t_end, full)
        self._note_x(t_end, y_end[0])
        if t_end >= self.T:
            return t_end, y_end, ('contact', i)
        jerk = self._normal_jerk_at_rest(t_end, y_end, i)
        # The event is an upward crossing, so jerk > 0 up to round-off; keep the
        # limits of the shifted events strictly on the right side.
        jerk = max(jerk, 1e-300)
        return t_end, y_end, ('free', i, 3, jerk / 6.0, 2, st.sigma * jerk * 0.5)

    def _segment_free(self, t: float, y: list, phase: tuple) -> tuple[float, list, tuple]:
        """Integrate a free flight to its next impact, turning point or the end."""
        _, dep, k, lim_g, kv, lim_v = phase
        events = self._free_events(t, dep, k, lim_g, kv, lim_v)
        sol = self._solve(self.rhs_free, t, y, events)
        nst = len(self.stops)
        hit = -1
        turned = False
        t_end = self.T
        if sol.status == 1:
            # One terminal root at most: the first in time (solve_ivp drops the rest).
            for i in range(nst + 1):
                if len(sol.t_events[i]):
                    t_end = float(sol.t_events[i][0])
                    y_end = sol.y_events[i][0].tolist()
                    if i < nst:
                        hit = i
                    else:
                        turned = True
        else:
            y_end = sol.y[:, -1].tolist()
        if turned:
            for i, st in enumerate(self.stops):
                gi = st.sigma * (y_end[2] - st.pos)
                if gi < 0.0:
                    t_end, y_end = self._graze_cut(t, t_end, np.asarray(y_end), i,
                                                   events[i])
                    hit = i
                    break
                if gi == 0.0:
                    hit = i
        self._commit(sol, t_end, list)
        self._note_x(t_end, y_end[0])
        if hit >= 0:
            return t_end, y_end, self._settle(t_end, y_end, hit)
        if turned:
            return t_end, y_end, self._turn_phase(t_end, y_end)
        return t_end, y_end, phase

    def _segment_hop(self, t: float, y: list, i: int, vn: float,
                     tau: float) -> tuple[float, list, tuple]:
        """
        Integrate a short flight (off stop i after a bounce, or i = -1), every step checked.

        Near lift-off (a_n about to change sign) the bounces on a stop become hops
        far shorter than the step the smooth motion allows, and one step can hold
        the top of the hop, the return through the stop, a shallow dip beyond it
        and the way back out: then neither the gap nor s' changes sign at the step
        ends, and the events see nothing. Over HOP_WINDOW predicted flights the
        integration keeps its interpolants, and each step's interpolant, a
        polynomial of degree 7 in the step fraction, is searched for its real roots
        (``_poly_crossing``), which no sampling can miss. If the hop has not come
        back by then, it is watched so again while a stop is predicted to be
        reached soon (``_next_flight``), else it is a flight like any other.
        """
        nst = len(self.stops)
        t_hi = min(self.T, t + HOP_WINDOW * tau)
        events = self._free_events(t, i, 1 if i >= 0 else 0, vn, 0, 0.0)
        del events[nst]  # no turning-point event: the polynomial check covers it
        sol = self._solve(self.rhs_free, t, y, events, t_hi=t_hi, dense=True)
        hit = -1
        t_end = t_hi
        if sol.status == 1:
            for j in range(nst):
                if len(sol.t_events[j]):
                    hit = j
                    t_end = float(sol.t_events[j][0])
                    y_end = sol.y_events[j][0].tolist()
        else:
            y_end = sol.y[:, -1].tolist()
        cross = self._poly_crossing(sol.sol, t, t_end, i)
        # The same root as the event's, to round-off, is no news.
        if cross is not None and cross[0] < t_end - 1e-12 * max(1.0, t_end):
            t_end, hit = cross
            y_end = sol.sol(t_end).tolist()
            self.n_grazes += 1
        self._commit(sol, t_end, list)
        self._note_x(t_end, y_end[0])
        if hit >= 0:
            return t_end, y_end, self._settle(t_end, y_end, hit)
        return t_end, y_end, self._next_flight(t_end, y_end)

    def _next_flight(self, t: float, y: list) -> tuple:
        """
        Phase of a flight that goes on at (t, y), off the stops, after a hop window.

        With the gap's present value, rate and acceleration held, the time to reach
        each stop is the first positive root of g + g' tau + g'' tau^2 / 2; if one
        is short the flight stays a hop.
        """
        if t >= self.T:
            return ('free', -1, 0, 0.0, 0, 0.0)
        self.n_extra += 1
        sdd = self.rhs_free(t, np.asarray(y))[3]
        tau = math.inf
        for st in self.stops:
            g, gd, gdd = st.sigma * (y[2] - st.pos), st.sigma * y[3], st.sigma * sdd
            if gdd == 0.0:
                roots = [-g / gd] if gd != 0.0 else []
            else:
                disc = gd * gd - 2.0 * gdd * g
                if disc < 0.0:
                    continue
                sq = math.sqrt(disc)
                roots = [(-gd - sq) / gdd, (-gd + sq) / gdd]
            tau = min([tau] + [r for r in roots if r > 0.0])
        if tau < self.t_hop:
            return ('hop', -1, 0.0, tau)
        if y[3] != 0.0:
            return ('free', -1, 0, 0.0, 0, 0.0)
        return self._turn_phase(t, y)

    def _poly_crossing(self, dense, t0: float, t_end: float,
                       dep: int) -> tuple[float, int] | None:
        """
        Return (t, stop) of the first entry into a stop before t_end, or None.

        scipy's DOP853 interpolant on a step is
        y_old + x (F0 + (1 - x) (F1 + x (F2 + ... ))), x the step fraction: its s
        component is rebuilt as a polynomial, the gap's real roots in (0, 1) split
        the step, and the first piece where the gap is negative starts at the
        crossing, which brentq then refines on the interpolant itself.
        """
        poly = np.polynomial.polynomial
        x_fac, omx_fac = np.array([0.0, 1.0]), np.array([1.0, -1.0])
        for ip in dense.interpolants:
            if ip.t_old >= t_end:
                break
            c = np.zeros(1)
            for n, f in enumerate(ip.F[::-1, 2]):
                c = poly.polymul(poly.polyadd(c, [f]), x_fac if n % 2 == 0 else omx_fac)
            best = None
            for j, st in enumerate(self.stops):
                gc = st.sigma * c
                gc[0] = st.sigma * (ip.y_old[2] - st.pos)
                if j == dep and ip.t_old == t0:
                    # g(0) = 0 exactly there: take that root out before solving.
                    roots = poly.polyroots(gc[1:])
                else:
                    roots = poly.polyroots(gc)
                real = sorted(r.real for r in roots if abs(r.imag) < 1e-9 and 0.0 < r.real < 1.0)
                pts = [0.0] + real + [1.0]
                for a, b, lo in zip(pts[1:], pts[2:], pts):
                    if poly.polyval(0.5 * (a + b), gc) < 0.0:
                        # The piece before a is >= 0 and the one after it < 0.
                        sig, pos, h, t_old = st.sigma, st.pos, ip.h, ip.t_old

                        def gap(tt: float, ip=ip, sig=sig, pos=pos) -> float:
                            return sig * (ip(tt)[2] - pos)
                        t_a, t_b = t_old + 0.5 * (lo + a) * h, t_old + 0.5 * (a + b) * h
                        if gap(t_a) > 0.0 > gap(t_b):
                            tc = brentq(gap, t_a, t_b, xtol=1e-15, rtol=4.0 * _EPS)
                        else:
                            tc = t_old + a * h
                        if best is None or tc < best[0]:
                            best = (tc, j)
                        break
            if best is not None:
                return best
        return None


def simulate_peer(*, absorber: str = 'single', mass: float = 1.0,
                  natural_frequency: float = 1.5, damping: float = 0.1,
                  amplitude: float = 0.5, frequency: float = 1.5, mass_ratio: float = 0.04,
                  restitution: float = 0.6, pendulum_frequency: float = 0.75,
                  clearance_angle: float = 0.1, gap: float = 1.0, gravity: float = 9.81,
                  duration: float = 300.0, steady_periods: int = 20, rtol: float = 1e-10,
                  atol: float = 1e-12, initial: Sequence[float] = (0.0, 0.0, 0.0, 0.0),
                  sample_times: Sequence[float] | None = None) -> dict:
    """
    Simulate one run of the absorber model with scipy's DOP853 and events.

    Parameters
    ----------
    absorber : str
        'none', 'single' (stop at phi = 0), 'double' (stops at +-alpha) or
        'classical' (impactor between walls at +-c).
    mass : float
        Main mass m1, kg.
    natural_frequency : float
        lambda = sqrt(k / m1), rad/s.
    damping : float
        b = d / m1, 1/s.
    amplitude : float
        Force amplitude P0, N (p0 = P0 / m1).
    frequency : float
        Excitation frequency Omega, rad/s; the phase is Omega t.
    mass_ratio : float
        mu = m2 / m1.
    restitution : float
        Coefficient of restitution r, in [0, 1].
    pendulum_frequency : float
        omega = sqrt(g / l), rad/s.
    clearance_angle : float
        alpha, rad (double stop).
    gap : float
        c, m, centre to each wall (classical).
    gravity : float
        g, m/s^2.
    duration : float
        Simulated time T, s.
    steady_periods : int
        Number N of excitation periods 2 pi / Omega at the end taken as steady state.
    rtol, atol : float
        solve_ivp tolerances (on x m, xd m/s, s rad or m, sd rad/s or m/s, and the
        two energy integrals J/kg).
    initial : sequence of float
        (x m, xd m/s, s rad or m, sd rad/s or m/s) at t = 0.
    sample_times : sequence of float, optional
        Increasing times in [0, T], s, at which to return the state.

    Returns
    -------
    dict
        ``a_max`` (m, max |x| over the run), ``a_ss`` (m, half the peak-to-peak of x
        over the last N periods), ``impacts_per_period`` (in that window),
        ``impact_speed_max`` (m/s, largest closing speed at the contact point over
        the run; ``impact_speed_max_ss`` in the window), ``damping_loss_per_period``
        and ``impact_loss_per_period`` (J, in the window), ``impacts`` (total
        Newton impacts), ``contacts`` (contact phases), ``grazes``, ``work_in``,
        ``damping_loss``, ``impact_loss``, ``energy_initial``, ``energy_final`` (J,
        whole run), ``final_state``, ``n_rhs`` (right-hand side evaluations),
        ``n_segments`` (solve_ivp calls), ``impact_log`` (array, columns
        ``IMPACT_FIELDS``), ``wall_s`` (s) and, if asked, ``samples`` (array of
        t, x, xd, s, sd).

    """
    return _Peer(absorber, mass, natural_frequency, damping, amplitude, frequency,
                 mass_ratio, restitution, pendulum_frequency, clearance_angle, gap, gravity,
                 duration, steady_periods, rtol, atol, initial, sample_times).run()


# The paper's cases: Omega = lambda = 1.5, omega = 0.75, mu = 0.04, r = 0.6, b = 0.1,
# p0 = 0.5 (the defaults of simulate_peer), 300 s, the last 20 periods as steady state.
_CASES = (
    ('single (Fig. 5)', {'absorber': 'single'}),
    ('double (Fig. 6, alpha = 0.1)', {'absorber': 'double', 'clearance_angle': 0.1}),
    ('classical (Fig. 12, c = 1; the paper: four impacts per period)',
     {'absorber': 'classical', 'gap': 1.0}),
    ('none (closed form p0 / sqrt((lambda^2 - Omega^2)^2 + (b Omega)^2) = 3.333333)',
     {'absorber': 'none'}),
)
_LADDER = (1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10, 1e-11, 1e-12, 1e-13)


def main(argv: Sequence[str] | None = None) -> None:
    """Print the metrics of the paper's cases at a ladder of tolerances (atol = rtol / 100)."""
    parser = argparse.ArgumentParser(description=main.__doc__)
    parser.add_argument('--repeat', type=int, default=3,
                        help='runs per tolerance; the wall time shown is the fastest')
    args = parser.parse_args(argv)
    cols = (('a_max', 'a_max m'), ('a_ss', 'a_ss m'), ('impacts_per_period', 'imp/per'),
            ('impact_speed_max', 'v_imp m/s'), ('damping_loss_per_period', 'E_damp J'),
            ('impact_loss_per_period', 'E_imp J'))
    for name, kw in _CASES:
        rows = []
        for rt in _LADDER:
            runs = [simulate_peer(rtol=rt, atol=rt * 1e-2, **kw) for _ in range(args.repeat)]
            res = runs[0]
            res['wall_s'] = min(r['wall_s'] for r in runs)
            rows.append((rt, res))
        ref = rows[-1][1]['a_ss']
        print(f'\n== {name}')
        print(f"{'rtol':>6} " + ' '.join(f'{c[1]:>13}' for c in cols)
              + f" {'a_ss rel.dev':>12} {'impacts':>7} {'n_rhs':>7} {'wall s':>7} {'RTF':>6}")
        for rt, res in rows:
            print(f'{rt:6.0e} ' + ' '.join(f'{res[c[0]]:13.9g}' for c in cols)
                  + f" {res['a_ss'] / ref - 1.0:12.1e} {res['impacts']:7d} {res['n_rhs']:7d}"
                  f" {res['wall_s']:7.3f} {res['duration'] / res['wall_s']:6.0f}")
        print(f'(a_ss rel.dev: against rtol {_LADDER[-1]:.0e}; RTF: simulated s per wall s)')


if __name__ == '__main__':
    main()

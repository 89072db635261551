"""
Periodic orbits by Newton shooting on the stroboscopic map, with their Floquet multipliers.

A periodic orbit of period N is a fixed point z* = P^N(z*) of the stroboscopic map
(the state at excitation phase 0, :mod:`pendimpact_ros.analysis.monodromy`). Newton's
method on G(z) = P^N(z) - z uses G' = M - I with the monodromy matrix M from the
saltation matrices, and converges quadratically from a settled run. The eigenvalues of
M at z* are the Floquet multipliers: the orbit is (asymptotically) stable when every one
lies inside the unit circle. A contact phase on the orbit makes M singular (zero
multipliers); M - I stays regular there. A neutral family (a multiplier 1, such as the
classical impactor floating without impacts) makes M - I singular: the least-squares
step then goes to the nearest member.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import numpy.typing as npt
from pendimpact_ros.analysis import monodromy as mono
from pendimpact_ros.analysis import stroboscopic as strobo
from pendimpact_ros.core import model
from pendimpact_ros.core.errors import AnalysisError, ConfigError
from pendimpact_ros.core.params import Params
from pendimpact_ros.core.records import Samples
from pendimpact_ros.core.simulator import Simulator

FloatArray = npt.NDArray[np.float64]

#: Shooting converges when |P^N(z) - z| <= TOL (1 + |z|) in the max norm.
TOL = 1e-9
MAX_ITERATIONS = 30
# Backtracking halvings of a Newton step that does not reduce the residual.
_HALVINGS = 8
# Samples per excitation period of the run that measures the orbit (min_gap).
_GAP_SAMPLES = 512

#: The names and order of ``analyze orbit --json`` (the issue fixes them).
JSON_FIELDS = ('period', 'state', 'multipliers', 'stable', 'a_ss', 'impacts_per_period',
               'impact_speed_max', 'min_gap', 'residual')


@dataclasses.dataclass(frozen=True)
class Orbit:
    """
    A periodic orbit and what it is like.

    Attributes
    ----------
    period
        Excitation periods per repetition (the smallest one).
    state : shape (4,)
        (x, dx/dt, s, ds/dt) on the orbit at excitation phase 0.
    multipliers
        Floquet multipliers, largest modulus first (two for the bare structure, whose
        absorber coordinate does not exist; four otherwise).
    monodromy
        The monodromy matrix they come from, shape (n, n).
    a_ss, impacts_per_period, impact_speed_max
        The metrics of DESIGN.md section 1 over one repetition of the orbit.
    min_gap
        Closest approach to a stop without impact [rad or m] (None: no such approach).
    residual
        max |P^N(z) - z| at the orbit's state.
    iterations
        Newton steps taken.
    contact_phases
        Contact phases per repetition.

    """

    period: int
    state: FloatArray
    multipliers: npt.NDArray[np.complex128]
    monodromy: FloatArray
    a_ss: float
    impacts_per_period: float
    impact_speed_max: float
    min_gap: float | None
    residual: float
    iterations: int
    contact_phases: int

    @property
    def stable(self) -> bool:
        """Return True when every multiplier lies inside the unit circle."""
        return bool(np.max(np.abs(self.multipliers)) < 1.0)

    def to_dict(self) -> dict[str, Any]:
        """Return the fields of ``analyze orbit --json``, in :data:`JSON_FIELDS` order."""
        values = {
            'period': self.period,
            'state': [float(v) for v in self.state],
            'multipliers': [[float(m.real), float(m.imag)] for m in self.multipliers],
            'stable': self.stable,
            'a_ss': self.a_ss,
            'impacts_per_period': self.impacts_per_period,
            'impact_speed_max': self.impact_speed_max,
            'min_gap': self.min_gap,
            'residual': self.residual,
        }
        return {name: values[name] for name in JSON_FIELDS}


def find_orbit(params: Params, *, period: int | None = None,
               start: npt.ArrayLike | None = None, settle_periods: int = 200) -> Orbit:
    """
    Find a periodic orbit by Newton shooting.

    Parameters
    ----------
    params
        The system; ``initial.state`` is where the settling run starts.
    period
        N, the orbit's period in excitation periods; by default the period of the
        settled run's stroboscopic samples (1 if they repeat with none up to 16, or when
        ``start`` is given).
    start : shape (4,), optional
        Shoot from this state at phase 0 instead of from a settled run.
    settle_periods
        Excitation periods of the settling run.

    Raises
    ------
    ConfigError
        For an invalid period or start.
    AnalysisError
        If the shooting does not converge.

    """
    if period is not None and not 1 <= period <= strobo.MAX_PERIOD * 4:
        raise ConfigError(f'period {period!r} is invalid: allowed is an integer in '
                          f'[1, {strobo.MAX_PERIOD * 4}]')
    if params['model.integrator'] != 'event':
        # The paper's Euler scheme has impacts at grid times, not located ones: its map is
        # another one than the one the saltation matrices linearise.
        raise ConfigError("a periodic orbit needs model.integrator 'event' (the located "
                          f"impacts), not {params['model.integrator']!r}")
    sim = Simulator(params)
    if start is None:
        if settle_periods < 1:
            raise ConfigError(f'settle periods {settle_periods!r} is invalid: allowed is '
                              'an integer >= 1')
        sim.run(settle_periods * mono.period_of(sim))
        states = strobo.samples(sim, 2 * strobo.MAX_PERIOD)
        if period is None:
            period = strobo.detect_period(states, sim.excitation[1]) or 1
        z = states[-1]
    else:
        z = np.array(start, dtype=float)
        if z.shape != (4,) or not np.all(np.isfinite(z)):
            raise ConfigError(f'start state {start!r} is invalid: allowed is 4 finite '
                              'numbers (x, dx/dt, s, ds/dt)')
        try:
            sim.reset(tuple(float(v) for v in z))
        except ConfigError as exc:
            # The simulator says what is wrong with a state outside the stops.
            reason = str(exc).split('is invalid: ', 1)[-1]
            raise ConfigError(f'start state {[float(v) for v in z]} is invalid: '
                              f'{reason}') from None
        period = period or 1
    z, passage, iterations = _shoot(sim, params, z, period)
    period, passage = _smallest_period(sim, params, passage, period)
    dims = 2 if params.absorber_type == 'none' else 4
    M = passage.monodromy[:dims, :dims]
    multipliers = np.asarray(np.linalg.eigvals(M), dtype=complex)
    order = np.lexsort((-multipliers.imag, -np.abs(multipliers)))
    metrics, gap = _measure(params, passage.start, period)
    return Orbit(
        period=period, state=passage.start, multipliers=multipliers[order], monodromy=M,
        a_ss=metrics[0], impacts_per_period=metrics[1], impact_speed_max=metrics[2],
        min_gap=gap, residual=_norm(passage.end - passage.start), iterations=iterations,
        contact_phases=passage.contact_phases)


def _norm(v: FloatArray) -> float:
    return float(np.max(np.abs(v)))


def _converged(z: FloatArray, residual: float) -> bool:
    return residual <= TOL * (1.0 + _norm(z))


def _shoot(sim: Simulator, params: Params, z: FloatArray,
           period: int) -> tuple[FloatArray, mono.Passage, int]:
    dims = 2 if params.absorber_type == 'none' else 4
    z = mono.admissible(params, z)
    passage = mono.passage(sim, z, period)
    z = passage.start
    residual = _norm(passage.end - z)
    for iteration in range(MAX_ITERATIONS + 1):
        if _converged(z, residual):
            return z, passage, iteration
        if iteration == MAX_ITERATIONS:
            break
        G = passage.monodromy[:dims, :dims] - np.eye(dims)
        F = (passage.end - z)[:dims]
        step = np.zeros(4)
        step[:dims] = np.linalg.lstsq(G, -F, rcond=1e-12)[0]
        # Backtrack while the map says the step makes things worse (far from the orbit,
        # or across a grazing where the map is not smooth).
        for _ in range(_HALVINGS):
            trial = mono.admissible(params, z + step)
            trial_residual = _norm(mono.strobe(sim, trial, period) - trial)
            if trial_residual < residual:
                break
            step *= 0.5
        passage = mono.passage(sim, trial, period)
        z = passage.start
        residual = _norm(passage.end - z)
    raise AnalysisError(
        f'the shooting for a period-{period} orbit did not converge in {MAX_ITERATIONS} '
        f'Newton steps (residual {residual:.3g} at state {[float(v) for v in z]}); try '
        'another --period or --from-state')


def _smallest_period(sim: Simulator, params: Params, passage: mono.Passage,
                     period: int) -> tuple[int, mono.Passage]:
    """Return the smallest divisor of ``period`` the orbit repeats with, and its passage."""
    z = passage.start
    for d in range(1, period):
        if period % d == 0 and _converged(z, _norm(mono.strobe(sim, z, d) - z)):
            return d, mono.passage(sim, z, d)
    return period, passage


def _measure(params: Params, z: FloatArray,
             period: int) -> tuple[tuple[float, float, float], float | None]:
    """Run one repetition of the orbit: (a_ss, impacts/period, impact speed), min_gap."""
    orbit_params = params.with_overrides({'initial.state': [float(v) for v in z]})
    T = orbit_params.excitation_period
    sim = Simulator(orbit_params, sample_rate=_GAP_SAMPLES / T)
    result = sim.run(period * T, steady_periods=period)
    m = result.metrics
    gap = min_gap(model.pack(orbit_params), result.output.samples,
                  result.output.impacts.t)
    # Counted, not the metric's impacts / (window length / T), which is 1.9999999999999996
    # as often as 2.
    return (m.a_ss, len(result.output.impacts) / period, m.impact_speed_max), gap


def min_gap(P: FloatArray, samples: Samples, impact_times: npt.ArrayLike) -> float | None:
    """
    Return the closest approach to a stop without impact, from dense samples.

    An approach is a local minimum of a gap g_j = sigma_j (s - b_j) in free flight: the
    normal velocity sigma_j ds/dt turns from negative to positive between two samples
    with no impact between them. Its value comes from the cubic Hermite interpolant of
    g and dg/dt there (error of order h^4). None when the motion has no such approach.
    """
    t = samples.t
    s = samples.s
    sd = samples.sd
    free = samples.mode < 0
    hits = np.sort(np.asarray(impact_times, dtype=float))
    best = math.inf
    for j in range(int(P[model.P_NSTOPS])):
        sign = P[model.P_STOP_SIGN + 2 * j]
        g = sign * (s - P[model.P_STOP_POS + 2 * j])
        gd = sign * sd
        turning = np.nonzero((gd[:-1] < 0.0) & (gd[1:] >= 0.0) & free[:-1] & free[1:])[0]
        for k in turning:
            # An impact between the samples reverses the velocity too: not an approach.
            i = np.searchsorted(hits, t[k], side='right')
            if i < len(hits) and hits[i] <= t[k + 1]:
                continue
            best = min(best, _hermite_min(t[k + 1] - t[k], g[k], g[k + 1], gd[k],
                                          gd[k + 1]))
    return float(best) if math.isfinite(best) else None


def _hermite_min(h: float, g0: float, g1: float, d0: float, d1: float) -> float:
    """Minimum over [0, h] of the cubic with values g0, g1 and slopes d0 < 0 <= d1."""
    # g(u) = g0 + d0 h u + c2 u^2 + c3 u^3 on u in [0, 1].
    a = d0 * h
    b_ = d1 * h
    c2 = 3.0 * (g1 - g0) - 2.0 * a - b_
    c3 = 2.0 * (g0 - g1) + a + b_
    roots = np.roots([3.0 * c3, 2.0 * c2, a]) if (c3 or c2) else np.array([])
    candidates = [0.0, 1.0] + [float(r.real) for r in np.atleast_1d(roots)
                               if abs(r.imag) < 1e-12 and 0.0 <= r.real <= 1.0]
    return min(g0 + a * u + c2 * u * u + c3 * u ** 3 for u in candidates)

"""
Stroboscopic samples (the state at excitation phase 0) and the period they repeat with.

An attractor of period p repeats its stroboscopic samples every p excitation periods;
a quasi-periodic or chaotic one (or a transient too slow for the run) never does, and
gets period 0.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import numpy.typing as npt
from pendimpact_ros.core.errors import IntegrationError
from pendimpact_ros.core.params import Params
from pendimpact_ros.core.simulator import Simulator

FloatArray = npt.NDArray[np.float64]

#: The longest period looked for [excitation periods].
MAX_PERIOD = 16

#: Two stroboscopic samples are the same point when every coordinate agrees to this
#: fraction of that coordinate's size on the attractor (plus :data:`FLOOR`). The
#: integration tolerance (model.rtol 1e-9) and the ends of impact accumulations leave
#: noise of order 1e-6 of a coordinate that is small at phase 0.
PERIOD_RTOL = 1e-5
FLOOR = 1e-9


def samples(sim: Simulator, count: int) -> FloatArray:
    """
    Advance ``count`` excitation periods and return the state after each, shape (count, 4).

    The simulator must be at phase 0 (a fresh or reset one, or after whole periods).
    """
    period = 2.0 * np.pi / sim.excitation[1]
    out = np.empty((count, 4))
    t0 = sim.t
    for k in range(count):
        sim.advance_to(t0 + (k + 1) * period)
        out[k] = sim.state
    return out


def tolerance(states: FloatArray, omega: float, rtol: float = PERIOD_RTOL) -> FloatArray:
    """
    Return the per-coordinate tolerance for samples ``states`` (n, 4), shape (4,).

    Each coordinate and its rate share one scale, the radius of their samples in the
    phase plane at the excitation frequency ``omega`` [rad/s]: max(|x|, |x'| / omega)
    for x and omega times that for x'. A coordinate that happens to be near 0 at phase
    0 (the bare structure's velocity at resonance) would otherwise get a tolerance
    below the integration error.
    """
    if not len(states):
        return np.full(4, FLOOR)
    peak = np.max(np.abs(states), axis=0)
    position = np.array([max(peak[0], peak[1] / omega), max(peak[2], peak[3] / omega)])
    scale = np.array([position[0], omega * position[0], position[1], omega * position[1]])
    return np.asarray(rtol * scale + FLOOR, dtype=float)


def detect_period(states: npt.ArrayLike, omega: float, max_period: int = MAX_PERIOD,
                  rtol: float = PERIOD_RTOL) -> int:
    """
    Return the smallest p <= max_period with z[k + p] == z[k] for every k, or 0.

    Parameters
    ----------
    states : shape (n, 4)
        Consecutive stroboscopic samples; p is looked for up to n - 1 (at least one
        pair to compare), so n = 20 samples tell periods up to 16 by 4 pairs or more.
    omega
        The excitation frequency [rad/s] (see :func:`tolerance`).
    max_period
        The longest period looked for.
    rtol
        See :data:`PERIOD_RTOL`.

    """
    z = np.asarray(states, dtype=float)
    n = len(z)
    tol = tolerance(z, omega, rtol)
    for p in range(1, min(max_period, n - 1) + 1):
        if np.all(np.abs(z[p:] - z[:-p]) <= tol):
            return p
    return 0


@dataclasses.dataclass(frozen=True)
class Ending:
    """
    How a run ends: its steady window at whole excitation periods.

    Attributes
    ----------
    a_ss, a_max
        Half the peak-to-peak of x in the window, and max |x| over the run [m].
    impacts_per_period
        Impacts counted in the window over its whole periods.
    impact_speed_max
        Largest contact-point speed before an impact in the window [m/s].
    period
        Period of the stroboscopic samples (0: none up to :data:`MAX_PERIOD`).
    strobe : shape (steady periods, 4)
        The states at phase 0 in the window, the last one the final state.
    impact_phases, impact_speeds
        Excitation phase [rad, 0..2 pi) and contact-point speed [m/s] of every impact in
        the window, for the impact map.
    periods
        Excitation periods run.
    status
        'ok', or why the run failed (its numbers are then NaN and its strobe empty).

    """

    a_ss: float
    a_max: float
    impacts_per_period: float
    impact_speed_max: float
    period: int
    strobe: FloatArray
    impact_phases: FloatArray
    impact_speeds: FloatArray
    periods: int
    status: str = 'ok'

    @property
    def state(self) -> FloatArray:
        """Return where the run ended, at phase 0: shape (4,)."""
        return np.asarray(self.strobe[-1], dtype=float)


def failed(periods: int, reason: str) -> Ending:
    """Return the ending of a run that failed after ``periods`` periods, for ``reason``."""
    nan = math.nan
    return Ending(nan, nan, nan, nan, 0, np.empty((0, 4)), np.empty(0), np.empty(0), periods,
                  status=reason)


def settle(params: Params, state: npt.ArrayLike, settle_periods: int, steady_periods: int,
           *, max_periods: int | None = None) -> Ending:
    """
    Run ``settle_periods`` excitation periods from ``state`` at phase 0; see :class:`Ending`.

    With ``max_periods``, a run whose stroboscopic samples repeat with no period goes on
    for ``settle_periods`` more at a time, up to ``max_periods`` in all: a slow transient
    then ends on its attractor, and what is still not periodic is quasi-periodic or
    chaotic.
    """
    start = [float(v) for v in np.asarray(state, dtype=float)]
    total = 0
    limit = max(max_periods or settle_periods, settle_periods)
    a_max = 0.0
    while True:
        ending = _settle_once(params.with_overrides({'initial.state': start}), settle_periods,
                              steady_periods)
        total += settle_periods
        a_max = max(a_max, ending.a_max)
        if ending.status != 'ok' or ending.period or total + settle_periods > limit:
            return dataclasses.replace(ending, a_max=a_max, periods=total)
        start = [float(v) for v in ending.state]


def _settle_once(params: Params, settle_periods: int, steady_periods: int) -> Ending:
    T = params.excitation_period
    # One sample per period, at t = k T: the stroboscopic samples.
    sim = Simulator(params, sample_rate=1.0 / T)
    try:
        result = sim.run(settle_periods * T, steady_periods=steady_periods)
    except IntegrationError as exc:
        return failed(settle_periods, str(exc))
    samples = result.output.samples
    # The samples at whole periods in the window, less the last (the sample grid k / rate
    # may or may not round onto the end time): the final state is that one.
    t = samples.t / T
    window = (t > settle_periods - steady_periods + 0.5) & (t < settle_periods - 0.5)
    strobe = np.vstack([samples.data[window][:, [1, 2, 4, 5]], [sim.state]])
    impacts = result.output.impacts
    steady = impacts.t >= (settle_periods - steady_periods) * T
    speeds = np.abs(impacts.v_before[steady])
    return Ending(
        a_ss=result.metrics.a_ss, a_max=result.metrics.a_max,
        impacts_per_period=len(speeds) / steady_periods,
        impact_speed_max=float(np.max(speeds)) if len(speeds) else 0.0,
        period=detect_period(strobe, 2.0 * math.pi / T), strobe=strobe,
        impact_phases=np.mod(impacts.t[steady], T) * (2.0 * math.pi / T),
        impact_speeds=speeds, periods=settle_periods)

"""
The quantities that say how well an absorber works (docs/physics.md, Metrics).

The definitions live here once. Offline runs fill :class:`RunExtrema` exactly inside
the compiled kernel (extrema located on the continuous extension); a consumer that only
sees published samples and impact events (``sweep --live``) fills it with
:class:`SeriesExtrema`; both become :class:`Metrics` through :func:`compute_metrics`.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Iterable

import numpy as np
import numpy.typing as npt

from pendimpact_ros.core.params import Params

#: Metric names, in the column order of results files.
METRIC_NAMES = (
    'a_max', 'a_ss', 'impacts_per_period', 'impact_speed_max', 'suppression',
    'damping_loss_per_period', 'impact_loss_per_period', 'contact_force_max',
    'contact_duration_min', 'penetration_max',
)

#: The metrics of compliant contacts: NaN with rigid stops (and where no contact ended).
CONTACT_METRIC_NAMES = ('contact_force_max', 'contact_duration_min', 'penetration_max')

#: Units of the metrics, for tables, plots and --help.
METRIC_UNITS = {
    'a_max': 'm', 'a_ss': 'm', 'impacts_per_period': '1/period', 'impact_speed_max': 'm/s',
    'suppression': '-', 'damping_loss_per_period': 'J/period',
    'impact_loss_per_period': 'J/period', 'contact_force_max': 'N', 'contact_duration_min': 's',
    'penetration_max': 'm',
}

METRIC_DESCRIPTIONS = {
    'a_max': "max |x| over the run, transient included (the paper's A_max)",
    'a_ss': 'half the peak-to-peak of x over the last steady_periods periods',
    'impacts_per_period': 'impacts in that window per excitation period',
    'impact_speed_max': 'largest contact-point speed just before an impact, whole run',
    'suppression': 'a_ss over the steady amplitude of the bare structure',
    'damping_loss_per_period': 'energy dissipated by the structure damper per period',
    'impact_loss_per_period': 'energy dissipated by impacts per period',
    'contact_force_max': 'largest peak force of a compliant contact, whole run (rigid: NaN)',
    'contact_duration_min': 'shortest compliant contact ending in separation (rigid: NaN)',
    'penetration_max': 'deepest penetration of a compliant contact, whole run (rigid: NaN)',
}


@dataclasses.dataclass(frozen=True)
class RunExtrema:
    """
    What a run leaves behind for the metrics.

    Attributes
    ----------
    x_abs_max
        max |x| over the run [m].
    window_x_min, window_x_max
        Extremes of x in the steady window [m].
    window_impacts
        Impacts in the window.
    window_periods
        Length of the window in excitation periods.
    impact_speed_max
        Largest contact-point speed before an impact over the run [m/s].
    window_damping_loss, window_impact_loss
        Energy dissipated in the window [J].
    contact_force_max, contact_duration_min, penetration_max
        Of the compliant contacts of the run (docs/contact.md): the largest peak force
        [N], the shortest duration of one that ended in separation [s], the deepest
        penetration [m]; NaN with rigid stops or without contacts.

    """

    x_abs_max: float
    window_x_min: float
    window_x_max: float
    window_impacts: int
    window_periods: float
    impact_speed_max: float
    window_damping_loss: float
    window_impact_loss: float
    contact_force_max: float = math.nan
    contact_duration_min: float = math.nan
    penetration_max: float = math.nan


@dataclasses.dataclass(frozen=True)
class Metrics:
    """The metrics of one run, under the names of results files."""

    a_max: float
    a_ss: float
    impacts_per_period: float
    impact_speed_max: float
    suppression: float
    damping_loss_per_period: float
    impact_loss_per_period: float
    contact_force_max: float = math.nan
    contact_duration_min: float = math.nan
    penetration_max: float = math.nan

    def to_dict(self) -> dict[str, float]:
        """Return ``{name: value}`` in the order of :data:`METRIC_NAMES`."""
        return {name: float(getattr(self, name)) for name in METRIC_NAMES}


def bare_amplitude(params: Params) -> float:
    """
    Steady amplitude of the structure without absorber [m].

    p0 / sqrt((lambda^2 - Omega^2)^2 + (b Omega)^2) with p0 = P0/m1: the closed form of
    the linear oscillator, 3.333 m for the paper's values at resonance.
    """
    v = params.values
    p0 = float(v['excitation.amplitude']) / float(v['structure.mass'])
    lam2 = float(v['structure.natural_frequency']) ** 2
    om = float(v['excitation.frequency'])
    b = float(v['structure.damping'])
    return p0 / math.hypot(lam2 - om * om, b * om)


def compute_metrics(extrema: RunExtrema, params: Params) -> Metrics:
    """Turn run extrema into metrics; ``params`` gives the bare-structure baseline."""
    a_ss = 0.5 * (extrema.window_x_max - extrema.window_x_min)
    periods = extrema.window_periods
    bare = bare_amplitude(params)
    per = (lambda value: value / periods) if periods > 0 else (lambda value: math.nan)
    return Metrics(
        a_max=extrema.x_abs_max,
        a_ss=a_ss,
        impacts_per_period=per(float(extrema.window_impacts)),
        impact_speed_max=extrema.impact_speed_max,
        suppression=a_ss / bare if bare > 0 else math.nan,
        damping_loss_per_period=per(extrema.window_damping_loss),
        impact_loss_per_period=per(extrema.window_impact_loss),
        contact_force_max=extrema.contact_force_max,
        contact_duration_min=extrema.contact_duration_min,
        penetration_max=extrema.penetration_max,
    )


class SeriesExtrema:
    """
    Accumulate :class:`RunExtrema` from sampled data, chunk by chunk.

    For consumers that see the motion only through samples (x at the publish times) and
    impact events, such as ``sweep --live``; the extrema are then those of the samples.

    Parameters
    ----------
    window_start, window_end
        The steady window [s]: samples and impacts at ``window_start <= t <=
        window_end`` count for it.
    period
        Excitation period [s], to express the window in periods.

    """

    def __init__(self, window_start: float, window_end: float, period: float) -> None:
        self.window_start = window_start
        self.window_end = window_end
        self.period = period
        self._x_abs_max = 0.0
        self._win_min = math.inf
        self._win_max = -math.inf
        self._win_impacts = 0
        self._speed_max = 0.0
        self._force_max = math.nan
        self._duration_min = math.nan
        self._penetration_max = math.nan
        self._first: dict[str, float] = {}
        self._last: dict[str, float] = {}

    def add_samples(self, t: npt.ArrayLike, x: npt.ArrayLike,
                    loss_damping: npt.ArrayLike | None = None,
                    loss_impact: npt.ArrayLike | None = None) -> None:
        """Add samples: times [s], x [m], cumulative damping and impact losses [J]."""
        t_arr = np.asarray(t, dtype=float)
        x_arr = np.asarray(x, dtype=float)
        if t_arr.size == 0:
            return
        self._x_abs_max = max(self._x_abs_max, float(np.max(np.abs(x_arr))))
        inside = (t_arr >= self.window_start) & (t_arr <= self.window_end)
        if not np.any(inside):
            return
        xi = x_arr[inside]
        self._win_min = min(self._win_min, float(np.min(xi)))
        self._win_max = max(self._win_max, float(np.max(xi)))
        for name, series in (('damp', loss_damping), ('imp', loss_impact)):
            if series is None:
                continue
            values = np.asarray(series, dtype=float)[inside]
            self._first.setdefault(name, float(values[0]))
            self._last[name] = float(values[-1])

    def add_impacts(self, t: Iterable[float], v_before: Iterable[float]) -> None:
        """Add impacts: times [s] and contact-point normal velocities before [m/s]."""
        for ti, vb in zip(t, v_before):
            self._speed_max = max(self._speed_max, abs(float(vb)))
            if self.window_start <= ti <= self.window_end:
                self._win_impacts += 1

    def add_contacts(self, force_max: Iterable[float], duration: Iterable[float],
                     penetration_max: Iterable[float],
                     settled: Iterable[bool] | None = None) -> None:
        """
        Add what compliant contacts report: peak force [N], duration [s], penetration [m].

        NaN values (rigid impacts) are left out; ``settled`` marks the contacts that
        ended at rest on the stop, whose duration does not count for the shortest (a
        log read back does not say: without it every duration counts).
        """
        flags = iter(settled) if settled is not None else None
        for force, length, depth in zip(force_max, duration, penetration_max):
            rested = bool(next(flags)) if flags is not None else False
            if not math.isnan(force):
                self._force_max = _nan_max(self._force_max, float(force))
            if not math.isnan(depth):
                self._penetration_max = _nan_max(self._penetration_max, float(depth))
            if not math.isnan(length) and not rested:
                self._duration_min = -_nan_max(-self._duration_min, -float(length))

    def result(self) -> RunExtrema:
        """Return the extrema gathered so far."""
        span = self.window_end - self.window_start
        return RunExtrema(
            x_abs_max=self._x_abs_max,
            window_x_min=self._win_min,
            window_x_max=self._win_max,
            window_impacts=self._win_impacts,
            window_periods=span / self.period if self.period > 0 else 0.0,
            impact_speed_max=self._speed_max,
            window_damping_loss=self._last.get('damp', math.nan) - self._first.get(
                'damp', math.nan),
            window_impact_loss=self._last.get('imp', math.nan) - self._first.get(
                'imp', math.nan),
            contact_force_max=self._force_max,
            contact_duration_min=self._duration_min,
            penetration_max=self._penetration_max,
        )


def _nan_max(current: float, value: float) -> float:
    return value if math.isnan(current) else max(current, value)

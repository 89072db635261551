"""
The one record of a sample and of an impact: columns, names, units, stamps.

The integrator writes its output into rows laid out here, and every reader (the node's
messages, the recorder, the log reader, the Rerun views, the live sweep) reads them
through the names defined here: :class:`Samples` and :class:`ImpactEvents` give each
column by name, :data:`SAMPLE_FIELDS` and :data:`IMPACT_FIELDS` name and unit every
column in order, and :func:`to_nanoseconds` is the one rounding of simulated time to
stamps and log times. This module imports numpy and the standard library only (not
numba), so that the processes that only read records load fast.

Columns of a sample row (``S_*``) and of an impact row (``E_*``) are plain integers so
that the compiled integrator can use them as constants.
"""

from __future__ import annotations

import dataclasses
import json
from typing import Any, Iterator, Sequence

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]

#: Nanoseconds per second, for stamps and log times.
NS_PER_S = 1_000_000_000


@dataclasses.dataclass(frozen=True)
class Field:
    """One column of a record: its name, unit and meaning."""

    name: str
    unit: str
    doc: str


# -- samples ---------------------------------------------------------------------------

S_T, S_X, S_XD, S_XDD, S_S, S_SD, S_SDD = 0, 1, 2, 3, 4, 5, 6
S_FORCE = 7
S_CONTACT = 8
S_THETA = 9
S_MODE = 10
S_ENERGY = 11
S_WORK = 12
S_DAMP = 13
S_IMP = 14
NS = 15

#: The columns of a sample row, in order (index = ``S_*``).
SAMPLE_FIELDS = (
    Field('t', 's', 'sample time'),
    Field('x', 'm', 'main-mass displacement'),
    Field('xd', 'm/s', 'main-mass velocity'),
    Field('xdd', 'm/s^2', 'main-mass acceleration'),
    Field('s', 'rad or m', 'absorber angle (pendulum) or position (classical)'),
    Field('sd', 'rad/s or m/s', 'absorber rate'),
    Field('sdd', 'rad/s^2 or m/s^2', 'absorber acceleration'),
    Field('force', 'N', 'excitation plus external force on the main mass'),
    Field('contact', 'N m or N', 'contact torque or force of the stop in contact (0 in flight)'),
    Field('theta', 'rad', 'excitation phase'),
    Field('mode', '-', '-1 in flight, else the index of the stop in contact'),
    Field('energy', 'J', 'kinetic plus potential energy'),
    Field('work', 'J', 'input work since the start'),
    Field('loss_damping', 'J', 'damping loss since the start'),
    Field('loss_impact', 'J', 'impact loss since the start'),
)

# -- impacts ---------------------------------------------------------------------------

E_T = 0
E_STOP = 1
E_VB = 2
E_VA = 3
E_IMPULSE = 4
E_ELOST = 5
E_X = 6
E_S = 7
E_DURATION = 8
E_FORCE_MAX = 9
E_PENETRATION_MAX = 10
E_RESIDUAL = 11
E_CONTACT = 12
E_INDEX = 13
E_XD_B = 14
E_XD_A = 15
E_SD_B = 16
E_SD_A = 17
NE = 18

#: The columns of an impact row, in order (index = ``E_*``). The first
#: :data:`MESSAGE_FIELDS` are the ``impacts`` message (docs/node.md); the rest are the
#: engine's own, and a log read back has NaN in them. A rigid impact has no duration, force
#: or penetration: NaN there. A compliant contact (docs/contact.md) is one row too, written
#: when it ends: ``t`` is its onset, and ``v_after``, ``xd_after``, ``sd_after`` are taken
#: where it ends.
IMPACT_FIELDS = (
    Field('t', 's', 'impact time (a compliant contact: its onset)'),
    Field('stop', '-', '-1 lower/left, +1 upper/right, 0 the single stop'),
    Field('v_before', 'm/s', 'normal relative velocity at the contact point before (< 0)'),
    Field('v_after', 'm/s', 'the same after (-r v_before, or 0 when contact begins)'),
    Field('impulse', 'N s', 'impulse at the contact point'),
    Field('energy_lost', 'J', 'kinetic energy lost (a compliant contact: dissipated in it)'),
    Field('x', 'm', 'main-mass displacement'),
    Field('s', 'rad or m', 'absorber coordinate, on the stop'),
    Field('duration', 's', 'how long a compliant contact lasts (NaN: rigid impact)'),
    Field('force_max', 'N', 'peak contact force at the contact point (NaN: rigid impact)'),
    Field('penetration_max', 'm', 'maximum penetration at the contact point (NaN: rigid)'),
    Field('gap_residual', 'rad or m', 'gap on the continuous extension at t, before projection'),
    Field('contact_begins', '-', '1 when the impact ends an accumulation and contact begins'),
    Field('stop_index', '-', 'which gap function of the model (the single stop has two faces)'),
    Field('xd_before', 'm/s', 'main-mass velocity before'),
    Field('xd_after', 'm/s', 'main-mass velocity after'),
    Field('sd_before', 'rad/s or m/s', 'absorber rate before'),
    Field('sd_after', 'rad/s or m/s', 'absorber rate after'),
)

#: How many leading impact columns the ``impacts`` message carries. The first eight kept
#: their meaning and order when the three of a compliant contact were appended; logs
#: written before carry eight (see :func:`impact_rows`).
MESSAGE_FIELDS = 11
#: The message length of logs written before compliant contacts were added.
MESSAGE_FIELDS_RIGID = 8


def to_nanoseconds(t: float) -> int:
    """
    Return simulated time ``t`` [s] in integer nanoseconds, rounded to the nearest.

    Sample times k / rate are not exact binary fractions; rounding (not truncating)
    puts them on the nanosecond grid k * 1e9 / rate wherever that is a whole number.
    Topic stamps and log times both come from here (or :func:`to_nanoseconds_array`,
    which rounds the same way), so they always agree.
    """
    return round(t * NS_PER_S)


def to_nanoseconds_array(t: FloatArray) -> npt.NDArray[np.int64]:
    """Return :func:`to_nanoseconds` of every element (round half to even, as round())."""
    return np.rint(np.asarray(t, dtype=np.float64) * NS_PER_S).astype(np.int64)


def impact_fields_json() -> str:
    """Return the ``impacts`` message fields as JSON, ``[{"name": ..., "unit": ...}, ...]``."""
    return json.dumps([{'name': f.name, 'unit': f.unit}
                       for f in IMPACT_FIELDS[:MESSAGE_FIELDS]])


def impact_rows(messages: Sequence[Sequence[float]]) -> FloatArray:
    """
    Return impact rows (columns :data:`IMPACT_FIELDS`) from ``impacts`` message values.

    Each message holds the leading :data:`MESSAGE_FIELDS` columns, or the first
    :data:`MESSAGE_FIELDS_RIGID` in logs written before contacts had a duration; the
    columns a message does not carry are NaN.
    """
    rows = np.full((len(messages), NE), np.nan)
    for row, values in zip(rows, messages):
        width = min(len(values), MESSAGE_FIELDS)
        row[:width] = values[:width]
    return rows


def _column(index: int, field: Field) -> Any:
    return property(lambda self: self.data[:, index], doc=f'{field.doc} [{field.unit}]')


@dataclasses.dataclass(frozen=True)
class Samples:
    """
    Samples of the motion at exact times, one row each (columns :data:`SAMPLE_FIELDS`).

    Each column is an attribute of its field's name (``samples.x``); energies, work and
    losses are [J] since the simulator started.
    """

    data: FloatArray

    def __len__(self) -> int:
        return int(self.data.shape[0])

    @classmethod
    def empty(cls, rows: int = 0) -> Samples:
        """Return ``rows`` samples with every column NaN (none by default)."""
        return cls(np.full((rows, NS), np.nan))

    @property
    def t_ns(self) -> npt.NDArray[np.int64]:
        """Return the sample times as stamps [ns]."""
        return to_nanoseconds_array(self.data[:, S_T])

    t = _column(S_T, SAMPLE_FIELDS[S_T])
    x = _column(S_X, SAMPLE_FIELDS[S_X])
    xd = _column(S_XD, SAMPLE_FIELDS[S_XD])
    xdd = _column(S_XDD, SAMPLE_FIELDS[S_XDD])
    s = _column(S_S, SAMPLE_FIELDS[S_S])
    sd = _column(S_SD, SAMPLE_FIELDS[S_SD])
    sdd = _column(S_SDD, SAMPLE_FIELDS[S_SDD])
    force = _column(S_FORCE, SAMPLE_FIELDS[S_FORCE])
    contact = _column(S_CONTACT, SAMPLE_FIELDS[S_CONTACT])
    theta = _column(S_THETA, SAMPLE_FIELDS[S_THETA])
    mode = _column(S_MODE, SAMPLE_FIELDS[S_MODE])
    energy = _column(S_ENERGY, SAMPLE_FIELDS[S_ENERGY])
    work = _column(S_WORK, SAMPLE_FIELDS[S_WORK])
    loss_damping = _column(S_DAMP, SAMPLE_FIELDS[S_DAMP])
    loss_impact = _column(S_IMP, SAMPLE_FIELDS[S_IMP])


@dataclasses.dataclass(frozen=True)
class ImpactEvent:
    """
    One impact: every column of :data:`IMPACT_FIELDS` as an attribute of its name.

    Attributes
    ----------
    t : impact time [s]
    stop : -1 lower/left, +1 upper/right, 0 the single stop
    v_before, v_after : normal relative velocity at the contact point [m/s]; negative
        approaching, so v_after = -r v_before (0 when persistent contact begins)
    impulse : impulse at the contact point [N s]
    energy_lost : kinetic energy lost [J]
    x : main-mass displacement [m]
    s : absorber coordinate [rad or m], on the stop
    duration : how long a compliant contact lasts [s]; NaN for a rigid impact
    force_max : its peak force at the contact point [N]; NaN for a rigid impact
    penetration_max : its maximum penetration at the contact point [m]; NaN for a rigid
        impact
    gap_residual : the gap on the continuous extension at t, before projection onto the
        stop [rad or m]
    contact_begins : True when this impact ends an accumulation and contact begins
    stop_index : which stop (gap function) of the model: with ``stop``, the single stop's
        two faces (phi = 0 and 2 pi) share label 0 and differ here
    xd_before, xd_after : main-mass velocity [m/s]
    sd_before, sd_after : absorber rate [rad/s or m/s]

    """

    t: float
    stop: int
    v_before: float
    v_after: float
    impulse: float
    energy_lost: float
    x: float
    s: float
    duration: float
    force_max: float
    penetration_max: float
    gap_residual: float
    contact_begins: bool
    stop_index: int
    xd_before: float
    xd_after: float
    sd_before: float
    sd_after: float

    #: Field names and units of the ``impacts`` message, in order.
    FIELDS = tuple((f.name, f.unit) for f in IMPACT_FIELDS[:MESSAGE_FIELDS])

    def message_values(self) -> list[float]:
        """Return the values of the ``impacts`` message (docs/node.md), in FIELDS order."""
        return [self.t, float(self.stop), self.v_before, self.v_after, self.impulse,
                self.energy_lost, self.x, self.s, self.duration, self.force_max,
                self.penetration_max]


@dataclasses.dataclass(frozen=True)
class ImpactEvents:
    """Impact events, one row each (columns :data:`IMPACT_FIELDS`)."""

    data: FloatArray

    def __len__(self) -> int:
        return int(self.data.shape[0])

    @classmethod
    def empty(cls, rows: int = 0) -> ImpactEvents:
        """Return ``rows`` impacts with every column NaN (none by default)."""
        return cls(np.full((rows, NE), np.nan))

    def __iter__(self) -> Iterator[ImpactEvent]:
        for row in self.data:
            yield ImpactEvent(
                t=float(row[E_T]), stop=int(row[E_STOP]), v_before=float(row[E_VB]),
                v_after=float(row[E_VA]), impulse=float(row[E_IMPULSE]),
                energy_lost=float(row[E_ELOST]), x=float(row[E_X]),
                s=float(row[E_S]), duration=float(row[E_DURATION]),
                force_max=float(row[E_FORCE_MAX]),
                penetration_max=float(row[E_PENETRATION_MAX]),
                gap_residual=float(row[E_RESIDUAL]),
                contact_begins=bool(row[E_CONTACT]), stop_index=_int_or(row[E_INDEX], -1),
                xd_before=float(row[E_XD_B]),
                xd_after=float(row[E_XD_A]), sd_before=float(row[E_SD_B]),
                sd_after=float(row[E_SD_A]))

    @property
    def message_rows(self) -> FloatArray:
        """Return the ``impacts`` message values of every impact, shape (n, MESSAGE_FIELDS)."""
        return self.data[:, :MESSAGE_FIELDS]

    t = _column(E_T, IMPACT_FIELDS[E_T])
    stop = _column(E_STOP, IMPACT_FIELDS[E_STOP])
    v_before = _column(E_VB, IMPACT_FIELDS[E_VB])
    v_after = _column(E_VA, IMPACT_FIELDS[E_VA])
    impulse = _column(E_IMPULSE, IMPACT_FIELDS[E_IMPULSE])
    energy_lost = _column(E_ELOST, IMPACT_FIELDS[E_ELOST])
    x = _column(E_X, IMPACT_FIELDS[E_X])
    s = _column(E_S, IMPACT_FIELDS[E_S])
    duration = _column(E_DURATION, IMPACT_FIELDS[E_DURATION])
    force_max = _column(E_FORCE_MAX, IMPACT_FIELDS[E_FORCE_MAX])
    penetration_max = _column(E_PENETRATION_MAX, IMPACT_FIELDS[E_PENETRATION_MAX])
    gap_residual = _column(E_RESIDUAL, IMPACT_FIELDS[E_RESIDUAL])
    stop_index = _column(E_INDEX, IMPACT_FIELDS[E_INDEX])

    @property
    def contact_begins(self) -> npt.NDArray[np.bool_]:
        """Return True where contact begins after the impact."""
        begins: npt.NDArray[np.bool_] = self.data[:, E_CONTACT] != 0.0
        return begins


def _int_or(value: float, default: int) -> int:
    # Logs read back have NaN in the engine-only columns.
    return default if value != value else int(value)


@dataclasses.dataclass(frozen=True)
class Output:
    """
    Samples and impacts, as one call to ``Simulator.advance_to`` produced them.

    ``end`` is the simulated time [s] that call advanced to (where it failed, for the
    output of a failure), NaN where not known (a log read back). The integrator stops
    there, so the ends of a run's outputs are what a replay must advance to as well.
    """

    samples: Samples
    impacts: ImpactEvents
    end: float = float('nan')

    @classmethod
    def empty(cls) -> Output:
        """Return an output with no samples and no impacts."""
        return cls(Samples.empty(), ImpactEvents.empty())

    @classmethod
    def concatenate(cls, outputs: list[Output]) -> Output:
        """Return the outputs one after another, as one."""
        if not outputs:
            return cls.empty()
        return cls(Samples(np.concatenate([o.samples.data for o in outputs])),
                   ImpactEvents(np.concatenate([o.impacts.data for o in outputs])),
                   outputs[-1].end)

"""
The text of the event log's lines: impacts, commands, parameter changes, the start.

Plain text from records, messages and parameters, with no Rerun in it: the visualiser
writes these lines live and ``review`` writes the same ones from a log, and what they
say is read (and tested) without a viewer.
"""

from __future__ import annotations

import math
from typing import Any

from pendimpact_ros.core.params import Params

#: Parameters left out of the event log: the sinks' own settings, not the run's.
NOT_LOGGED = ('record.', 'rerun.')


def start_line(params: Params) -> str:
    """Return the event-log line of the start of a run: the absorber and its parameters."""
    return f'absorber {params.absorber_type}; parameters: ' + ', '.join(
        f'{k}={v}' for k, v in params.to_flat().items() if not k.startswith(NOT_LOGGED))


def changed_parameters(old: Params, new: Params) -> list[str]:
    """Return ``name old → new`` for each parameter of the run that ``new`` changes."""
    before, after = old.to_flat(), new.to_flat()
    return [f'{name} {before.get(name)} → {value}' for name, value in after.items()
            if before.get(name) != value and not name.startswith(NOT_LOGGED)]


def impact_line(stop: int, v_before: float, v_after: float, energy_lost: float,
                duration: float = math.nan, force_max: float = math.nan,
                penetration_max: float = math.nan) -> str:
    """
    Return the event-log line of one impact or compliant contact, short enough to read whole.

    Its time is the row's own column. A compliant contact adds its duration, peak force
    and deepest penetration (NaN, so left out, for a rigid impact).
    """
    where = {-1: 'lower stop', 1: 'upper stop', 0: 'stop'}.get(stop, f'stop {stop}')
    line = f'{where}: v {v_before:+.4g} → {v_after:+.4g} m/s, {energy_lost:.3g} J'
    if math.isfinite(duration):
        line += (f'; {_si(duration, "s")}, peak {_si(force_max, "N")}, '
                 f'{_si(penetration_max, "m")} deep')
    return line


def _si(value: float, unit: str) -> str:
    """Return ``value unit`` with an SI prefix (1.23 ms, 27.6 kN, 0.45 mm)."""
    if not math.isfinite(value) or value == 0.0:
        return f'{value:.3g} {unit}'
    for factor, prefix in ((1e9, 'G'), (1e6, 'M'), (1e3, 'k'), (1.0, ''), (1e-3, 'm'),
                           (1e-6, 'µ')):
        if abs(value) >= factor:
            return f'{value / factor:.3g} {prefix}{unit}'
    return f'{value / 1e-9:.3g} n{unit}'


def describe(message: Any) -> str:
    """Return a short text for a command message (excitation, forces, joint commands, services)."""
    data = getattr(message, 'data', None)
    if data is not None and not isinstance(data, (str, bytes, bool, int, float)):
        return '[' + ', '.join(f'{float(v):.6g}' for v in data) + ']'
    wrench = getattr(message, 'wrench', None)
    if wrench is not None:
        return f'force.x = {float(wrench.force.x):.6g} N'
    effort = getattr(message, 'effort', None)
    if effort is not None and hasattr(message, 'name'):
        # A joint command (ros2_control's JointState): what each joint is driven with.
        driven = [f'{name} effort {float(value):.6g} N'
                  for name, value in zip(message.name, effort)]
        others = [f for f in ('position', 'velocity') if len(getattr(message, f, ()))]
        return ', '.join(driven + [f'{f} {list(getattr(message, f))}' for f in others]) or \
            'no joint driven'
    fields = getattr(message, '__slots__', ())
    parts = [f'{f.lstrip("_")}={getattr(message, f)!r}' for f in fields
             if not f.startswith('_check')]
    return ', '.join(parts) if parts else type(message).__name__

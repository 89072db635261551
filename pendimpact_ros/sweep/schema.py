"""
Sweep files: a sweep file becomes a typed :class:`Sweep` with its runs, or a clear error.

A sweep file (docs/sweeps.md) names a parameter file, overrides, and what varies::

    base: ../paper_single.yaml       # relative to this file; default: built-in values
    title: Fig. 7                    # optional, for the plots
    set: {absorber.restitution: 0.6}
    duration: 300                    # s per run (default 300)
    steady_periods: 20               # window for a_ss and impacts_per_period (default 20)
    vary:                            # cartesian product, the last entry varying fastest
      excitation.frequency: {start: 0.5, stop: 2.5, num: 201}   # spacing: linear or log
      absorber.pendulum_frequency: [0.5, 0.75, 1.0]
    sets:                            # and/or explicit sets, each combined with every
      - {absorber.type: single}      # point of `vary`
    record: runs/{index:04d}.mcap    # optional per-run outputs, relative to --out
    rerun: runs/{index:04d}.rrd

:func:`load_sweep` validates all of it before anything runs and raises
:class:`~pendimpact_ros.core.errors.ConfigError` naming the file, the key and the reason.
The module imports no engine, no ROS and no plotting library.

The pieces are for other files in the sweep file's style too (an optimizer's ``over:``
load cases and ``vary:`` bounds, say); each takes ``where``, the text that starts its
error messages (``'FILE: over: '``), and raises ConfigError:

- :func:`check_keys`: a mapping with only the allowed keys (nearest one suggested);
- :func:`parse_base`: the ``base`` parameter file, relative to the file naming it;
- :func:`parse_parameters`: a ``set:``-style mapping of parameters to values;
- :func:`parse_name`: a dotted parameter name a run may take (not a node-only one,
  :func:`check_sweepable`);
- :func:`parse_axes` / :func:`parse_axis`: ``vary:``-style values of parameters, each a
  list or a ``{start, stop, num, spacing}`` range (:func:`parse_range`), as
  :class:`Axis` objects; :func:`grid` is their cartesian product;
- :func:`parse_sets`: a ``sets:`` list of parameter mappings;
- :func:`parse_bounds`: ``[low, high]`` of a numeric parameter;
- :func:`parse_duration`, :func:`parse_steady_periods`: the run settings;
- :func:`digest`: the fingerprint of what an output folder was made for.
"""

from __future__ import annotations

import collections
import dataclasses
import difflib
import hashlib
import itertools
import json
import math
import os
from pathlib import Path
from typing import Any, Collection, Iterable, Mapping

import numpy as np
from pendimpact_ros import __version__
from pendimpact_ros.core.errors import ConfigError
from pendimpact_ros.core.param_specs import NODE_ONLY_PREFIXES, spec, SPEC_BY_NAME
from pendimpact_ros.core.param_specs import unknown_name_message
from pendimpact_ros.core.params import flatten, Params, read_param_file, read_yaml_file
from pendimpact_ros.sweep.continuation import check_continuable, CONTINUATION_DIRECTIONS
from pendimpact_ros.sweep.continuation import DEFAULT_SETTLE_PERIODS
from pendimpact_ros.sweep.outputs import output_writer, OUTPUT_WRITERS
from pendimpact_ros.sweep.tasks import format_value, Run

#: Keys a sweep file may have.
SWEEP_KEYS = ('base', 'title', 'set', 'duration', 'steady_periods', 'vary', 'sets',
              'record', 'rerun', 'continuation', 'settle_periods')
#: Keys of a range in ``vary``.
RANGE_KEYS = ('start', 'stop', 'num', 'spacing')
SPACINGS = ('linear', 'log')

DEFAULT_DURATION = 300.0
DEFAULT_STEADY_PERIODS = 20


#: Version of the output folder's layout, part of the fingerprint.
_LAYOUT = 1


@dataclasses.dataclass(frozen=True)
class Sweep:
    """
    A validated sweep file.

    Attributes
    ----------
    path
        The sweep file.
    base
        The parameter file its ``base`` names, or None for the built-in defaults.
    common
        Parameters every run shares before its varied values: base and ``set``, flat.
    columns
        The varied parameters, ``vary`` entries first, then the keys of ``sets`` in the
        order they first appear; the first is the x axis of the plots.
    runs
        Every parameter set, in sweep order.
    duration
        Simulated time per run [s].
    steady_periods
        Excitation periods at the end of a run over which the steady metrics are taken.
    log_columns
        Varied parameters given as a log-spaced range (plotted on a log axis).
    title
        Title for the plots ('' for none).
    outputs
        Per-run output patterns, ``{'record': 'runs/{index:04d}.mcap', ...}``, relative
        to the output folder.
    continuation
        '' for independent runs from ``initial.state``; 'up', 'down' or 'both': the one
        varied parameter is stepped through its values, each point settling for
        ``settle_periods`` excitation periods from where the previous one ended.
    settle_periods
        Of a continuation: excitation periods per point (``duration`` is not used).

    """

    path: Path
    base: Path | None
    common: Mapping[str, Any]
    columns: tuple[str, ...]
    runs: tuple[Run, ...]
    duration: float
    steady_periods: int
    log_columns: frozenset[str] = frozenset()
    title: str = ''
    outputs: Mapping[str, str] = dataclasses.field(default_factory=dict)
    continuation: str = ''
    settle_periods: int = DEFAULT_SETTLE_PERIODS

    def __len__(self) -> int:
        return len(self.runs)

    def describe(self, mode: str = 'offline') -> dict[str, Any]:
        """
        Return what decides whether old rows of a results table are still valid.

        Everything but the varied values themselves: adding points to a sweep keeps the
        rows already computed; changing anything here makes them a different sweep.
        """
        common = {name: _jsonable(value) for name, value in sorted(self.common.items())
                  if name not in self.columns and not name.startswith(NODE_ONLY_PREFIXES)}
        return {
            'layout': _LAYOUT, 'version': __version__, 'mode': mode,
            'duration': self.duration, 'steady_periods': self.steady_periods,
            'columns': list(self.columns), 'common': common,
        }

    def fingerprint(self, mode: str = 'offline') -> str:
        """Return a digest of :meth:`describe`, stored beside the results."""
        return digest(self.describe(mode))


def digest(description: Mapping[str, Any]) -> str:
    """Return the SHA-256 of ``description`` as canonical JSON: a folder's fingerprint."""
    text = json.dumps(description, sort_keys=True, separators=(',', ':'))
    return hashlib.sha256(text.encode('utf-8')).hexdigest()


def load_sweep(path: str | Path) -> Sweep:
    """
    Read and validate a sweep file.

    Raises
    ------
    ConfigError
        If the file cannot be read, is not valid YAML, or anything in it is invalid;
        the message names the file, the key and the reason.

    """
    path = Path(path)
    return parse_sweep(read_yaml_file(path, 'sweep file'), path=path)


def parse_sweep(document: Any, *, path: Path) -> Sweep:
    """Validate the contents of a sweep file; ``path`` is where it came from."""
    where = f'{path}: '
    check_keys(document, SWEEP_KEYS, where)
    if 'vary' not in document and 'sets' not in document:
        raise ConfigError(f'{where}nothing to sweep: give `vary` (parameters and their '
                          'values) or `sets` (a list of parameter sets)')
    base_path, common = parse_base(document.get('base'), path, f'{where}base: ')
    overrides = parse_parameters(document.get('set') or {}, f'{where}set: ')
    common.update(overrides)
    try:
        Params(common)
    except ConfigError as exc:
        raise ConfigError(f'{where}set: {exc}') from None

    duration = parse_duration(document.get('duration', DEFAULT_DURATION),
                              f'{where}duration: ')
    steady = parse_steady_periods(document.get('steady_periods', DEFAULT_STEADY_PERIODS),
                                  f'{where}steady_periods: ')
    title = document.get('title', '')
    if not isinstance(title, str):
        raise ConfigError(f'{where}title: expected a string, got {quote(title)}')

    vary = document.get('vary')
    axes = parse_axes(vary, where, fixed=overrides) if vary is not None else {}
    sets = parse_sets(document.get('sets'), where, set(axes))
    columns = tuple(axes) + tuple(dict.fromkeys(k for s in sets for k in s))
    outputs = {key: _output_pattern(document[key], f'{where}{key}: ', key)
               for key in OUTPUT_WRITERS if document.get(key) not in (None, False)}

    runs: list[Run] = []
    seen: dict[tuple[Any, ...], int] = {}
    points = grid(axes)
    for chosen in sets:
        for point in points:
            values = dict(common)
            values.update(point)
            values.update(chosen)
            index = len(runs)
            try:
                params = Params(values)
            except ConfigError as exc:
                label = ', '.join(f'{c} = {_fmt(values.get(c))}' for c in columns)
                raise ConfigError(f'{where}run {index} ({label}): {exc}') from None
            run = Run(index, tuple(params[c] for c in columns), params)
            if run.key in seen:
                label = ', '.join(f'{c} = {k}' for c, k in zip(columns, run.key))
                raise ConfigError(f'{where}runs {seen[run.key]} and {index} are the same '
                                  f'parameter set ({label})')
            seen[run.key] = index
            runs.append(run)
    log_columns = frozenset(name for name, axis in axes.items() if axis.log)
    continuation, settle = _parse_continuation(document, where, columns, outputs, steady)
    return Sweep(path=path, base=base_path, common=common, columns=columns,
                 runs=tuple(runs), duration=duration, steady_periods=steady,
                 log_columns=log_columns, title=title, outputs=outputs,
                 continuation=continuation, settle_periods=settle)


def _parse_continuation(document: Mapping[str, Any], where: str, columns: tuple[str, ...],
                        outputs: Mapping[str, str], steady: int) -> tuple[str, int]:
    """Check ``continuation`` and ``settle_periods``; return them ('' if not given)."""
    direction = document.get('continuation')
    if direction is None:
        if 'settle_periods' in document:
            raise ConfigError(f'{where}settle_periods: goes with `continuation` (a sweep '
                              'runs each point for `duration`)')
        return '', DEFAULT_SETTLE_PERIODS
    key = f'{where}continuation: '
    if direction not in CONTINUATION_DIRECTIONS:
        raise ConfigError(f'{key}{quote(direction)} is invalid: allowed is '
                          f'{", ".join(CONTINUATION_DIRECTIONS)}')
    if 'sets' in document or len(columns) != 1:
        raise ConfigError(f'{key}a continuation steps one parameter: give `vary` one '
                          'parameter and no `sets`')
    check_continuable(columns[0], key)
    for name in ('duration', *outputs):
        if name in document:
            raise ConfigError(f'{key}{name}: not for a continuation, whose points run on '
                              'from each other for settle_periods excitation periods each')
    settle = parse_steady_periods(document.get('settle_periods', DEFAULT_SETTLE_PERIODS),
                                  f'{where}settle_periods: ')
    if steady > settle:
        raise ConfigError(f'{where}steady_periods: {steady} is invalid: allowed is at most '
                          f'settle_periods = {settle}')
    return str(direction), settle


# -- the pieces of a sweep file, for files in its style -------------------------------


@dataclasses.dataclass(frozen=True)
class Axis:
    """
    The values one parameter takes, from a list or a range.

    Attributes
    ----------
    name
        The parameter's dotted name.
    values
        Its values, checked against its declaration (so typed as declared), distinct.
    log
        True if given as a log-spaced range (to plot on a log axis).

    """

    name: str
    values: tuple[Any, ...]
    log: bool = False


def check_keys(document: Any, allowed: Collection[str], where: str) -> Mapping[str, Any]:
    """Check that ``document`` is a mapping with only ``allowed`` keys; return it."""
    if not isinstance(document, Mapping):
        raise ConfigError(f'{where}expected a mapping with the keys '
                          f'{", ".join(allowed)}, got {quote(document)}')
    for key in document:
        if key not in allowed:
            raise ConfigError(f'{where}{key}: unknown key{suggest(str(key), allowed)}; '
                              f'allowed are {", ".join(allowed)}')
    return document


def parse_base(base: Any, path: Path, where: str) -> tuple[Path | None, dict[str, Any]]:
    """
    Read the parameter file ``base`` names, relative to the file ``path`` that names it.

    Returns the file (None if ``base`` is None: the built-in defaults) and its
    parameters, flat and not yet validated together (overrides come first).
    """
    if base is None:
        return None, {}
    if not isinstance(base, str) or not base:
        raise ConfigError(f'{where}expected the path of a parameter file, got '
                          f'{quote(base)}')
    base_path = (path.parent / base) if not os.path.isabs(base) else Path(base)
    if not base_path.is_file():
        raise ConfigError(f'{where}no parameter file {base_path}')
    try:
        return base_path, dict(read_param_file(base_path))
    except ConfigError as exc:
        raise ConfigError(f'{where}{exc}') from None


def parse_duration(value: Any, where: str) -> float:
    """Check the simulated time per run [s]: a finite number > 0."""
    return parse_number(value, where, 'the simulated time per run, a finite number > 0 [s]',
                        positive=True)


def parse_steady_periods(value: Any, where: str) -> int:
    """Check the steady window: an integer number of excitation periods >= 1."""
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ConfigError(f'{where}{quote(value)} is invalid: allowed is an integer >= 1 '
                          '(excitation periods)')
    return value


def check_sweepable(name: str, where: str) -> None:
    """Refuse a parameter of the node alone (:data:`NODE_ONLY_PREFIXES`)."""
    if name.startswith(NODE_ONLY_PREFIXES):
        raise ConfigError(f'{where}{name} belongs to the node and has no effect on a sweep '
                          'run; set it on the node (or in the base file) instead')


def parse_parameters(mapping: Any, where: str) -> dict[str, Any]:
    """Validate a mapping of parameter values (nested or dotted names), flat."""
    if not isinstance(mapping, Mapping):
        raise ConfigError(f'{where}expected a mapping of parameters to values, got '
                          f'{quote(mapping)}')
    flat = flatten(mapping, where=where)
    checked: dict[str, Any] = {}
    for name, value in flat.items():
        check_sweepable(name, f'{where.rstrip(": ")}.{name}: ')
        try:
            checked[name] = spec(name).check(value)
        except ConfigError as exc:
            raise ConfigError(f'{where.rstrip(": ")}.{name}: {exc}') from None
    return checked


def parse_name(name: Any, where: str, *, key: str = 'vary') -> str:
    """Check that ``name``, under ``key`` in a file, is a parameter a run may take."""
    text = str(name)
    if text not in SPEC_BY_NAME:
        raise ConfigError(where + unknown_name_message(text) + f' ({key} takes dotted '
                          'names such as absorber.mass_ratio)')
    check_sweepable(text, where)
    return text


def parse_axes(mapping: Any, where: str, *, key: str = 'vary',
               fixed: Collection[str] = ()) -> dict[str, Axis]:
    """
    Validate a mapping of parameters to their values: ``vary:`` of a sweep file.

    Parameters
    ----------
    mapping
        ``{name: [values] or {start, stop, num, spacing}}``, dotted names.
    where
        The start of error messages, e.g. ``'FILE: '``; each names ``key.name``.
    key
        The mapping's key in the file, for the messages.
    fixed
        Parameters given elsewhere (``set:``), which may not vary too.

    Returns
    -------
    dict
        The axes by parameter name, in the file's order.

    """
    if not isinstance(mapping, Mapping) or not mapping:
        raise ConfigError(f'{where}{key}: expected a mapping of parameter names to lists '
                          'of values or {start, stop, num} ranges, got ' + quote(mapping))
    axes: dict[str, Axis] = {}
    for raw, entry in mapping.items():
        at = f'{where}{key}.{raw}: '
        name = parse_name(raw, at, key=key)
        if name in fixed:
            raise ConfigError(f'{at}{name} is both in `set` and in `{key}`; the value in '
                              '`set` would never be used: remove one')
        axes[name] = parse_axis(name, entry, at)
    return axes


def parse_axis(name: str, entry: Any, where: str) -> Axis:
    """
    Validate the values of parameter ``name``: a list, or a range (:func:`parse_range`).

    A ``float[]`` parameter (``initial.state``) takes a list of lists. ``where`` is the
    start of error messages, e.g. ``'FILE: vary.excitation.frequency: '``.
    """
    name = parse_name(name, where)
    declared = spec(name)
    log = False
    if isinstance(entry, Mapping):
        values = parse_range(entry, name, where)
        log = entry.get('spacing') == 'log'
    elif isinstance(entry, list) and (declared.kind != 'float[]' or (
            entry and all(isinstance(e, list) for e in entry))):
        if not entry:
            raise ConfigError(f'{where}the list of values is empty')
        values = []
        for i, value in enumerate(entry):
            try:
                values.append(declared.check(value))
            except ConfigError as exc:
                raise ConfigError(f'{where.rstrip(": ")}[{i}]: {exc}') from None
    else:
        raise ConfigError(f'{where}expected a list of values or a range {{start, stop, '
                          f'num}}, got {quote(entry)} (a single value belongs in '
                          '`set`)')
    repeated = [v for v, n in collections.Counter(map(format_value, values)).items()
                if n > 1]
    if repeated:
        raise ConfigError(f'{where}the value {repeated[0]} is given more than once')
    return Axis(name, tuple(values), log)


def parse_range(entry: Mapping[str, Any], name: str, where: str) -> list[Any]:
    """
    Expand ``{start, stop, num, spacing}`` into values of parameter ``name``.

    ``num`` values from ``start`` to ``stop``, both included, evenly spaced (``linear``,
    the default) or in geometric progression (``log``); each checked as the parameter
    declares it (an ``int`` parameter needs whole values).
    """
    declared = spec(name)
    if not isinstance(entry, Mapping):
        raise ConfigError(f'{where}expected a range {{start, stop, num}}, got '
                          f'{quote(entry)}')
    for k in entry:
        if k not in RANGE_KEYS:
            raise ConfigError(f'{where}unknown range key {k!r}'
                              f'{suggest(str(k), RANGE_KEYS)}; a range has '
                              f'{", ".join(RANGE_KEYS)}')
    missing = [k for k in ('start', 'stop', 'num') if k not in entry]
    if missing:
        raise ConfigError(f'{where}the range lacks {", ".join(missing)}')
    if declared.kind not in ('float', 'int'):
        raise ConfigError(f'{where}a range needs a numeric parameter; {name} is '
                          f'{declared.allowed()}: give a list of values')
    start = parse_number(entry['start'], f'{where}start: ', 'a finite number')
    stop = parse_number(entry['stop'], f'{where}stop: ', 'a finite number')
    num = entry['num']
    if isinstance(num, bool) or not isinstance(num, int) or num < 1:
        raise ConfigError(f'{where}num: {quote(num)} is invalid: allowed is an integer '
                          '>= 1 (the number of values, both ends included)')
    spacing = entry.get('spacing', 'linear')
    if spacing not in SPACINGS:
        raise ConfigError(f'{where}spacing: {quote(spacing)} is invalid: allowed is '
                          f'{" or ".join(SPACINGS)}')
    if num > 1 and start == stop:
        raise ConfigError(f'{where}start and stop are both {_fmt(start)}: {num} equal '
                          'values')
    if spacing == 'log' and not (start > 0 and stop > 0):
        raise ConfigError(f'{where}a log range needs start > 0 and stop > 0, got start = '
                          f'{_fmt(start)}, stop = {_fmt(stop)}')
    if spacing == 'log':
        points = np.geomspace(start, stop, num)
    else:
        points = np.linspace(start, stop, num)
    values: list[Any] = []
    for i, x in enumerate(points):
        value: float | int = float(x)
        if declared.kind == 'int':
            if value != round(value):
                raise ConfigError(f'{where}{name} takes integers, but the range gives '
                                  f'{_fmt(value)}')
            value = int(round(value))
        try:
            values.append(declared.check(value))
        except ConfigError as exc:
            end = 'start' if i == 0 else 'stop' if i == num - 1 else f'value {i}'
            raise ConfigError(f'{where}{end}: {exc}') from None
    return values


def parse_sets(sets: Any, where: str, varied: Collection[str]) -> list[dict[str, Any]]:
    """
    Validate ``sets:``, a list of parameter mappings; none is one empty set.

    ``where`` starts the messages (``'FILE: '``); ``varied`` are the parameters of
    ``vary``, which a set may not give too.
    """
    if sets is None:
        return [{}]
    if not isinstance(sets, list) or not sets:
        raise ConfigError(f'{where}sets: expected a non-empty list of parameter mappings, '
                          f'got {quote(sets)}')
    checked = []
    for i, entry in enumerate(sets):
        values = parse_parameters(entry if entry is not None else {}, f'{where}sets[{i}]: ')
        both = sorted(set(values) & set(varied))
        if both:
            raise ConfigError(f'{where}sets[{i}].{both[0]}: {both[0]} is also in `vary`; '
                              'a parameter is varied in one place only')
        checked.append(values)
    return checked


def parse_bounds(name: Any, entry: Any, where: str, *,
                 key: str = 'vary') -> tuple[float, float]:
    """
    Validate ``[low, high]``, the bounds of numeric parameter ``name`` (a design variable).

    Both ends must be values the parameter allows, and ``low < high``. ``where`` starts
    the messages, e.g. ``'FILE: vary.absorber.mass_ratio: '``.
    """
    name = parse_name(name, where, key=key)
    declared = spec(name)
    if declared.kind not in ('float', 'int'):
        raise ConfigError(f'{where}bounds need a numeric parameter; {name} is '
                          f'{declared.allowed()}')
    if not isinstance(entry, (list, tuple)) or len(entry) != 2:
        raise ConfigError(f'{where}expected bounds [low, high], got {quote(entry)}')
    low = parse_number(entry[0], f'{where}low: ', 'a finite number')
    high = parse_number(entry[1], f'{where}high: ', 'a finite number')
    if not low < high:
        raise ConfigError(f'{where}the bounds [{_fmt(low)}, {_fmt(high)}] are invalid: '
                          'allowed is low < high')
    for end, value in (('low', low), ('high', high)):
        try:
            declared.check(int(value) if declared.kind == 'int' and value == round(value)
                           else value)
        except ConfigError as exc:
            raise ConfigError(f'{where}{end}: {exc}') from None
    return low, high


def grid(axes: Mapping[str, Axis]) -> list[dict[str, Any]]:
    """Return every combination of the axes' values, the last axis varying fastest."""
    names = list(axes)
    return [dict(zip(names, point))
            for point in itertools.product(*(axis.values for axis in axes.values()))]


def _output_pattern(value: Any, where: str, key: str) -> str:
    """Validate a per-run output pattern; check that its writer is installed."""
    suffix = OUTPUT_WRITERS[key][2]
    if value is True:
        value = f'runs/{{index:04d}}{suffix}'
    if not isinstance(value, str) or not value:
        raise ConfigError(f'{where}expected true or a file name pattern such as '
                          f'runs/{{index:04d}}{suffix}, got {quote(value)}')
    try:
        names = {value.format(index=0), value.format(index=1)}
    except (KeyError, IndexError, ValueError) as exc:
        raise ConfigError(f'{where}{value!r} is not a valid pattern ({exc}); the one '
                          'field is {index}, e.g. runs/{index:04d}' + suffix) from None
    if len(names) != 2:
        raise ConfigError(f'{where}{value!r} gives every run the same file: put {{index}} '
                          'in it')
    if not value.endswith(suffix):
        raise ConfigError(f'{where}{value!r}: the file name must end in {suffix}')
    try:
        output_writer(key)
    except ConfigError as exc:
        raise ConfigError(f'{where}{exc}') from None
    return value


def parse_number(value: Any, where: str, allowed: str, *, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(
            value) or (positive and value <= 0):
        raise ConfigError(f'{where}{quote(value)} is invalid: allowed is {allowed}')
    return float(value)


def suggest(name: str, choices: Iterable[str]) -> str:
    close = difflib.get_close_matches(name, list(choices), n=1, cutoff=0.6)
    return f' (did you mean {close[0]!r}?)' if close else ''


def quote(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + '...'


def _fmt(value: Any) -> str:
    return f'{value:g}' if isinstance(value, float) else str(value)


def _jsonable(value: Any) -> Any:
    return list(value) if isinstance(value, tuple) else value

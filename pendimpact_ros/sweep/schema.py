"""
Parameter sweeps: a sweep file becomes a list of runs, run offline, kept in a table.

A sweep file (DESIGN.md section 4) names a parameter file, overrides, and what varies::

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
The module imports no ROS and no plotting library.

The per-run outputs (``record``, ``rerun``) are checked here, their writers are in
:mod:`pendimpact_ros.sweep.outputs`.
"""

from __future__ import annotations

import collections
import dataclasses
import hashlib
import itertools
import json
import math
import os
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np
from pendimpact_ros import __version__
from pendimpact_ros.core.errors import ConfigError
from pendimpact_ros.core.params import flatten, Params, read_param_file, spec
from pendimpact_ros.core.params import read_yaml_file, SPEC_BY_NAME, unknown_name_message
from pendimpact_ros.sweep.outputs import output_writer, OUTPUT_WRITERS
from pendimpact_ros.sweep.tasks import format_value, Run

#: Keys a sweep file may have.
SWEEP_KEYS = ('base', 'title', 'set', 'duration', 'steady_periods', 'vary', 'sets',
              'record', 'rerun')

#: Keys of a range in ``vary``.
RANGE_KEYS = ('start', 'stop', 'num', 'spacing')
SPACINGS = ('linear', 'log')

DEFAULT_DURATION = 300.0
DEFAULT_STEADY_PERIODS = 20

#: Parameters of the node alone: an offline run ignores them, a live sweep cannot set
#: them (they are read-only or belong to the node), so a sweep file may not set them.
NODE_ONLY_PREFIXES = ('sim.', 'record.', 'rerun.', 'external_force.')

#: Version of the output folder's layout, part of the fingerprint.
_LAYOUT = 1


# -- the sweep file ------------------------------------------------------------------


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
        text = json.dumps(self.describe(mode), sort_keys=True, separators=(',', ':'))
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
    if not isinstance(document, Mapping):
        raise ConfigError(f'{where}expected a mapping with the keys '
                          f'{", ".join(SWEEP_KEYS)}, got {_short(document)}')
    for key in document:
        if key not in SWEEP_KEYS:
            raise ConfigError(f'{where}{key}: unknown key{_suggest(str(key), SWEEP_KEYS)}; '
                              f'allowed are {", ".join(SWEEP_KEYS)}')
    if 'vary' not in document and 'sets' not in document:
        raise ConfigError(f'{where}nothing to sweep: give `vary` (parameters and their '
                          'values) or `sets` (a list of parameter sets)')

    base_path: Path | None = None
    common: dict[str, Any] = {}
    if document.get('base') is not None:
        base = document['base']
        if not isinstance(base, str) or not base:
            raise ConfigError(f'{where}base: expected the path of a parameter file, got '
                              f'{_short(base)}')
        base_path = (path.parent / base) if not os.path.isabs(base) else Path(base)
        if not base_path.is_file():
            raise ConfigError(f'{where}base: no parameter file {base_path}')
        try:
            common.update(read_param_file(base_path))
        except ConfigError as exc:
            raise ConfigError(f'{where}base: {exc}') from None

    overrides = _parameters(document.get('set') or {}, f'{where}set: ')
    common.update(overrides)
    try:
        Params(common)
    except ConfigError as exc:
        raise ConfigError(f'{where}set: {exc}') from None

    duration = _number(document.get('duration', DEFAULT_DURATION), f'{where}duration: ',
                       'the simulated time per run, a finite number > 0 [s]',
                       positive=True)
    steady = document.get('steady_periods', DEFAULT_STEADY_PERIODS)
    if isinstance(steady, bool) or not isinstance(steady, int) or steady < 1:
        raise ConfigError(f'{where}steady_periods: {_short(steady)} is invalid: allowed is '
                          'an integer >= 1 (excitation periods)')
    title = document.get('title', '')
    if not isinstance(title, str):
        raise ConfigError(f'{where}title: expected a string, got {_short(title)}')

    axes, log_columns = _vary(document.get('vary'), where, set(overrides))
    sets = _sets(document.get('sets'), where, set(axes))
    columns = tuple(axes) + tuple(dict.fromkeys(k for s in sets for k in s))
    outputs = {key: _output_pattern(document[key], f'{where}{key}: ', key)
               for key in OUTPUT_WRITERS if document.get(key) not in (None, False)}

    runs: list[Run] = []
    seen: dict[tuple[Any, ...], int] = {}
    points = list(itertools.product(*axes.values()))
    for chosen in sets:
        for point in points:
            values = dict(common)
            values.update(zip(axes, point))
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
    return Sweep(path=path, base=base_path, common=common, columns=columns,
                 runs=tuple(runs), duration=duration, steady_periods=steady,
                 log_columns=frozenset(log_columns), title=title, outputs=outputs)


def _parameters(mapping: Any, where: str) -> dict[str, Any]:
    """Validate a mapping of parameter values (nested or dotted names)."""
    if not isinstance(mapping, Mapping):
        raise ConfigError(f'{where}expected a mapping of parameters to values, got '
                          f'{_short(mapping)}')
    flat = flatten(mapping, where=where)
    checked: dict[str, Any] = {}
    for name, value in flat.items():
        _check_sweepable(name, f'{where.rstrip(": ")}.{name}: ')
        try:
            checked[name] = spec(name).check(value)
        except ConfigError as exc:
            raise ConfigError(f'{where.rstrip(": ")}.{name}: {exc}') from None
    return checked


def _check_sweepable(name: str, where: str) -> None:
    if name.startswith(NODE_ONLY_PREFIXES):
        raise ConfigError(f'{where}{name} belongs to the node and has no effect on a sweep '
                          'run; set it on the node (or in the base file) instead')


def _vary(vary: Any, where: str, fixed: set[str]) -> tuple[dict[str, list[Any]], set[str]]:
    """Validate ``vary``: parameter -> values; return the values and the log axes."""
    if vary is None:
        return {}, set()
    if not isinstance(vary, Mapping) or not vary:
        raise ConfigError(f'{where}vary: expected a mapping of parameter names to lists '
                          'of values or {start, stop, num} ranges, got ' + _short(vary))
    axes: dict[str, list[Any]] = {}
    log_columns: set[str] = set()
    for name, entry in vary.items():
        key = f'{where}vary.{name}: '
        name = str(name)
        if name not in SPEC_BY_NAME:
            raise ConfigError(key + unknown_name_message(name) + ' (vary takes dotted '
                              'names such as absorber.mass_ratio)')
        _check_sweepable(name, key)
        if name in fixed:
            raise ConfigError(f'{key}{name} is both in `set` and in `vary`; the value in '
                              '`set` would never be used: remove one')
        declared = spec(name)
        if isinstance(entry, Mapping):
            values = _range(entry, key, name)
            if entry.get('spacing') == 'log':
                log_columns.add(name)
        elif isinstance(entry, list) and (declared.kind != 'float[]' or (
                entry and all(isinstance(e, list) for e in entry))):
            if not entry:
                raise ConfigError(f'{key}the list of values is empty')
            values = []
            for i, value in enumerate(entry):
                try:
                    values.append(declared.check(value))
                except ConfigError as exc:
                    raise ConfigError(f'{where}vary.{name}[{i}]: {exc}') from None
        else:
            raise ConfigError(f'{key}expected a list of values or a range {{start, stop, '
                              f'num}}, got {_short(entry)} (a single value belongs in '
                              '`set`)')
        repeated = [v for v, n in collections.Counter(map(format_value, values)).items()
                    if n > 1]
        if repeated:
            raise ConfigError(f'{key}the value {repeated[0]} is given more than once')
        axes[name] = values
    return axes, log_columns


def _range(entry: Mapping[str, Any], key: str, name: str) -> list[Any]:
    """Expand ``{start, stop, num, spacing}`` into values of parameter ``name``."""
    declared = spec(name)
    for k in entry:
        if k not in RANGE_KEYS:
            raise ConfigError(f'{key}unknown range key {k!r}{_suggest(str(k), RANGE_KEYS)}; '
                              f'a range has {", ".join(RANGE_KEYS)}')
    missing = [k for k in ('start', 'stop', 'num') if k not in entry]
    if missing:
        raise ConfigError(f'{key}the range lacks {", ".join(missing)}')
    if declared.kind not in ('float', 'int'):
        raise ConfigError(f'{key}a range needs a numeric parameter; {name} is '
                          f'{declared.allowed()}: give a list of values')
    start = _number(entry['start'], f'{key}start: ', 'a finite number')
    stop = _number(entry['stop'], f'{key}stop: ', 'a finite number')
    num = entry['num']
    if isinstance(num, bool) or not isinstance(num, int) or num < 1:
        raise ConfigError(f'{key}num: {_short(num)} is invalid: allowed is an integer >= 1 '
                          '(the number of values, both ends included)')
    spacing = entry.get('spacing', 'linear')
    if spacing not in SPACINGS:
        raise ConfigError(f'{key}spacing: {_short(spacing)} is invalid: allowed is '
                          f'{" or ".join(SPACINGS)}')
    if num > 1 and start == stop:
        raise ConfigError(f'{key}start and stop are both {_fmt(start)}: {num} equal values')
    if spacing == 'log' and not (start > 0 and stop > 0):
        raise ConfigError(f'{key}a log range needs start > 0 and stop > 0, got start = '
                          f'{_fmt(start)}, stop = {_fmt(stop)}')
    if spacing == 'log':
        grid = np.geomspace(start, stop, num)
    else:
        grid = np.linspace(start, stop, num)
    values: list[Any] = []
    for i, x in enumerate(grid):
        value: float | int = float(x)
        if declared.kind == 'int':
            if value != round(value):
                raise ConfigError(f'{key}{name} takes integers, but the range gives '
                                  f'{_fmt(value)}')
            value = int(round(value))
        try:
            values.append(declared.check(value))
        except ConfigError as exc:
            end = 'start' if i == 0 else 'stop' if i == num - 1 else f'value {i}'
            raise ConfigError(f'{key}{end}: {exc}') from None
    return values


def _sets(sets: Any, where: str, varied: set[str]) -> list[dict[str, Any]]:
    """Validate ``sets``; no sets is one empty set (the sweep is then ``vary`` alone)."""
    if sets is None:
        return [{}]
    if not isinstance(sets, list) or not sets:
        raise ConfigError(f'{where}sets: expected a non-empty list of parameter mappings, '
                          f'got {_short(sets)}')
    checked = []
    for i, entry in enumerate(sets):
        values = _parameters(entry if entry is not None else {}, f'{where}sets[{i}]: ')
        both = sorted(set(values) & varied)
        if both:
            raise ConfigError(f'{where}sets[{i}].{both[0]}: {both[0]} is also in `vary`; '
                              'a parameter is varied in one place only')
        checked.append(values)
    return checked


def _output_pattern(value: Any, where: str, key: str) -> str:
    """Validate a per-run output pattern; check that its writer is installed."""
    suffix = OUTPUT_WRITERS[key][2]
    if value is True:
        value = f'runs/{{index:04d}}{suffix}'
    if not isinstance(value, str) or not value:
        raise ConfigError(f'{where}expected true or a file name pattern such as '
                          f'runs/{{index:04d}}{suffix}, got {_short(value)}')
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


def _number(value: Any, where: str, allowed: str, *, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(
            value) or (positive and value <= 0):
        raise ConfigError(f'{where}{_short(value)} is invalid: allowed is {allowed}')
    return float(value)


def _suggest(name: str, choices: Iterable[str]) -> str:
    import difflib
    close = difflib.get_close_matches(name, list(choices), n=1, cutoff=0.6)
    return f' (did you mean {close[0]!r}?)' if close else ''


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + '...'


def _fmt(value: Any) -> str:
    return f'{value:g}' if isinstance(value, float) else str(value)


def _jsonable(value: Any) -> Any:
    return list(value) if isinstance(value, tuple) else value

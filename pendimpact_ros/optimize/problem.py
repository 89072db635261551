"""
The design problem: an optimization file becomes design variables, load cases and goals.

An optimization file is written in the sweep file's style (docs/sweeps.md)::

    base: ../paper_single.yaml          # a parameter file, relative to this file
    title: ...                          # optional, for the plots
    set: {absorber.restitution: 0.6}    # optional overrides, as in sweep files
    duration: 300                       # s per run, from the base's initial state
    steady_periods: 20
    vary:                               # design variables and their bounds
      absorber.pendulum_frequency: [0.4, 1.6]
      absorber.mass_ratio: [0.02, 0.10]
    over:                               # load cases: a sweep's `vary` (ranges, lists, grid)
      excitation.frequency: {start: 1.3, stop: 1.7, num: 21}
    minimize: {metric: a_ss, reduce: max}    # or maximize:; reduce over the load cases
    constraints:                             # metric: {max: and/or min:, reduce:}
      impact_speed_max: {max: 6.0, reduce: max}
    detuning: {structure.natural_frequency: 0.05}   # also judge at -5 % and +5 %
    seed: 1
    budget: 2000                        # designs evaluated (each on every load case)
    popsize: 15                         # differential evolution: popsize x variables
    tol: 0                              # stop early when the population agrees (0: never)

Everything that a sweep file also has (base, set, duration, steady_periods, the ranges
and lists of ``over``) is read by the sweep's own reader,
:func:`pendimpact_ros.sweep.schema.parse_sweep`, so the two files mean the same.
:func:`load_problem` validates all of it and raises ConfigError naming the file, the key
and the reason. The module imports no scipy and runs nothing.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from pathlib import Path
from typing import Any, Mapping

from pendimpact_ros import __version__
from pendimpact_ros.core.errors import ConfigError
from pendimpact_ros.core.metrics import METRIC_NAMES
from pendimpact_ros.core.param_specs import NODE_ONLY_PREFIXES, spec
from pendimpact_ros.core.params import flatten, Params, read_yaml_file
# The sweep's helpers for what both files share: one wording of the same checks.
from pendimpact_ros.sweep.schema import check_keys, digest, parse_bounds, parse_name
from pendimpact_ros.sweep.schema import parse_number, parse_sweep, quote, suggest, Sweep
from pendimpact_ros.sweep.tasks import Run, Task

#: Keys an optimization file may have.
PROBLEM_KEYS = ('base', 'title', 'set', 'duration', 'steady_periods', 'vary', 'over',
                'minimize', 'maximize', 'constraints', 'detuning', 'attractors', 'seed',
                'budget', 'popsize', 'tol')

#: How a metric's values over the load cases become one number.
REDUCES = ('max', 'mean', 'min')

#: Keys of ``minimize``/``maximize`` and of a constraint.
GOAL_KEYS = ('metric', 'reduce')
CONSTRAINT_KEYS = ('max', 'min', 'reduce')

DEFAULT_SEED = 0
#: The largest side k of an ``attractors`` grid: 32 x 32 = 1024 runs per load case.
MAX_ATTRACTOR_GRID = 32
DEFAULT_BUDGET = 1000
DEFAULT_POPSIZE = 15

#: The columns of a design's metrics: each metric reduced each way over its runs.
METRIC_COLUMNS = tuple(f'{reduce}({metric})' for metric in METRIC_NAMES
                       for reduce in REDUCES)

#: Version of the output folder's layout, part of the fingerprint.
_LAYOUT = 1

#: A design: the values of the design variables, in the order of ``vary``.
Design = tuple[float, ...]


def column(metric: str, reduce: str) -> str:
    """Return the name of a reduced metric, ``max(a_ss)``: a column of history.csv."""
    return f'{reduce}({metric})'


@dataclasses.dataclass(frozen=True)
class Variable:
    """A design variable: a float parameter and its bounds ``low < high``."""

    name: str
    low: float
    high: float


@dataclasses.dataclass(frozen=True)
class Goal:
    """The objective: ``sense`` ('minimize' or 'maximize') ``reduce(metric)``."""

    metric: str
    reduce: str
    sense: str = 'minimize'

    @property
    def column(self) -> str:
        """Return the reduced metric's name, e.g. ``max(a_ss)``."""
        return column(self.metric, self.reduce)


@dataclasses.dataclass(frozen=True)
class Constraint:
    """
    A limit on a reduced metric: ``low <= reduce(metric) <= high`` (None: no bound).

    The violation of a design is the distance beyond the bound over the bound's size
    (1 for a bound of 0), so that limits in different units add up in proportion.
    """

    metric: str
    reduce: str
    low: float | None = None
    high: float | None = None

    @property
    def column(self) -> str:
        """Return the reduced metric's name, e.g. ``max(impact_speed_max)``."""
        return column(self.metric, self.reduce)

    def violation(self, value: float) -> float:
        """Return how far ``value`` is beyond the bounds, relative; 0 when inside."""
        excess = 0.0
        if self.high is not None and value > self.high:
            excess = (value - self.high) / (abs(self.high) or 1.0)
        if self.low is not None and value < self.low:
            excess = (self.low - value) / (abs(self.low) or 1.0)
        return excess

    def describe(self) -> str:
        """Say the limit in words: ``max(impact_speed_max) <= 6``."""
        parts = []
        if self.low is not None:
            parts.append(f'{self.low:g} <=')
        parts.append(self.column)
        if self.high is not None:
            parts.append(f'<= {self.high:g}')
        return ' '.join(parts)


@dataclasses.dataclass(frozen=True)
class Problem:
    """
    A validated optimization file.

    Attributes
    ----------
    path
        The file.
    base
        The parameter file its ``base`` names, or None for the built-in defaults.
    common
        Parameters every run shares: base and ``set``, flat.
    variables
        The design variables, in file order.
    load_cases
        The load cases (the sweep runs of ``over``; one, the base, without it).
    case_columns
        The parameters ``over`` varies, in file order.
    detuning
        Parameter -> relative detuning d: every load case runs at (1 - d), 1 and (1 + d)
        times that parameter's value, every combination of the detuned parameters.
    objective, constraints
        What is optimized and what limits it.
    duration, steady_periods
        Per run, as in a sweep file.
    seed, budget, popsize, tol
        Of the differential evolution (:mod:`pendimpact_ros.optimize.search`).
    title
        For the plots ('' for none).
    attractors
        N = k x k: every run starts from each state of the attractor scan's default
        k x k grid (:func:`pendimpact_ros.analysis.attractors.default_grid`) instead of
        ``initial.state``, so that a design is judged by the worst of the motions it
        can end on; 0: from ``initial.state`` alone.

    """

    path: Path
    base: Path | None
    common: Mapping[str, Any]
    variables: tuple[Variable, ...]
    load_cases: tuple[Run, ...]
    case_columns: tuple[str, ...]
    detuning: Mapping[str, float]
    objective: Goal
    constraints: tuple[Constraint, ...]
    duration: float
    steady_periods: int
    seed: int = DEFAULT_SEED
    budget: int = DEFAULT_BUDGET
    popsize: int = DEFAULT_POPSIZE
    tol: float = 0.0
    title: str = ''
    attractors: int = 0

    @property
    def names(self) -> tuple[str, ...]:
        """Return the design variables' parameter names."""
        return tuple(v.name for v in self.variables)

    @property
    def population(self) -> int:
        """Return the designs per generation of the differential evolution."""
        return self.popsize * len(self.variables)

    @property
    def detuned(self) -> tuple[tuple[float, ...], ...]:
        """Return the relative offsets of each run of a load case, nominal included."""
        return tuple(itertools.product(*((-d, 0.0, d) for d in self.detuning.values())))

    @property
    def starts(self) -> int:
        """Return the initial states each run of a load case starts from (1: its own)."""
        return max(1, self.attractors)

    @property
    def runs_per_design(self) -> int:
        """Return how many simulations judge one design."""
        return len(self.load_cases) * len(self.detuned) * self.starts

    def base_design(self) -> Design:
        """Return the design of the base file (its values of the design variables)."""
        values = Params(self.common)
        return tuple(float(values[v.name]) for v in self.variables)

    def in_bounds(self, design: Design) -> bool:
        """Say whether ``design`` lies within the variables' bounds."""
        return all(v.low <= x <= v.high for v, x in zip(self.variables, design))

    def run_values(self, design: Design) -> list[dict[str, Any]]:
        """
        Return the flat parameter values of every run that judges ``design``.

        Load case by load case, each with its detuned variants, each of those from every
        start (:attr:`attractors`); not validated here (the worker builds the Params and
        reports an invalid set as a failed run).
        """
        chosen = dict(zip(self.names, design))
        runs = []
        for case in self.load_cases:
            values = case.params.to_flat()
            values.update(chosen)
            for offsets in self.detuned:
                detuned = dict(values)
                for name, offset in zip(self.detuning, offsets):
                    if offset:
                        detuned[name] = float(values[name]) * (1.0 + offset)
                runs.extend(self._from_starts(detuned))
        return runs

    def _from_starts(self, values: dict[str, Any]) -> list[dict[str, Any]]:
        """Return ``values`` once from each start of the attractor grid, or as it is."""
        if not self.attractors:
            return [values]
        # The grid's ranges follow the run's own parameters (the pendulum frequency,
        # the gap, the excitation frequency): imported here, as the engine comes with it.
        from pendimpact_ros.analysis.attractors import default_grid

        try:
            grid = default_grid(Params(values), math.isqrt(self.attractors))
        except ConfigError:
            return [values] * self.attractors    # invalid: each run fails, with the reason
        return [dict(values, **{'initial.state': [float(v) for v in state]})
                for state in grid.states().reshape(-1, 4)]

    def tasks(self, design: Design, table: str = 'design') -> list[Task]:
        """Return the runs that judge ``design`` as the sweep's tasks for a worker."""
        return [Task(table, index, values, self.duration, self.steady_periods)
                for index, values in enumerate(self.run_values(design))]

    def run_labels(self) -> list[dict[str, Any]]:
        """Return what tells the runs of a design apart: load case values, detuning."""
        labels: list[dict[str, Any]] = []
        for case in self.load_cases:
            for offsets in self.detuned:
                label = dict(zip(self.case_columns, case.values))
                label.update({f'detuning({name})': offset
                              for name, offset in zip(self.detuning, offsets)})
                if self.attractors:
                    labels.extend(dict(label, start=k) for k in range(self.attractors))
                else:
                    labels.append(label)
        return labels

    def with_first_bound(self, bound: float) -> Problem:
        """Return the problem with the first constraint's one bound set to ``bound``."""
        first = self.constraints[0]
        if first.high is not None:
            changed = dataclasses.replace(first, high=bound)
        else:
            changed = dataclasses.replace(first, low=bound)
        return dataclasses.replace(self, constraints=(changed, *self.constraints[1:]))

    def describe(self) -> dict[str, Any]:
        """
        Return what decides whether a design's metrics in history.csv are still valid.

        The runs that judge a design (base, overrides, load cases, detuning, duration),
        not the goals, bounds, seed or budget: those choose designs, and a design's
        metrics do not depend on why it was chosen.
        """
        names = set(self.names)
        common = {name: _jsonable(value) for name, value in sorted(self.common.items())
                  if name not in names and name not in self.case_columns
                  and not name.startswith(NODE_ONLY_PREFIXES)}
        return {
            'layout': _LAYOUT, 'version': __version__,
            'duration': self.duration, 'steady_periods': self.steady_periods,
            'variables': list(self.names), 'over': list(self.case_columns),
            'load_cases': [list(case.key) for case in self.load_cases],
            'detuning': dict(self.detuning), 'common': common,
            # Only when given: folders made before the key existed keep their fingerprint.
            **({'attractors': self.attractors} if self.attractors else {}),
        }

    def fingerprint(self) -> str:
        """Return a digest of :meth:`describe`, stored beside the history."""
        return digest(self.describe())


def load_problem(path: str | Path) -> Problem:
    """
    Read and validate an optimization file.

    Raises
    ------
    ConfigError
        If the file cannot be read, is not valid YAML, or anything in it is invalid;
        the message names the file, the key and the reason.

    """
    path = Path(path)
    return parse_problem(read_yaml_file(path, 'optimization file'), path=path)


def parse_problem(document: Any, *, path: Path) -> Problem:
    """Validate the contents of an optimization file; ``path`` is where it came from."""
    where = f'{path}: '
    check_keys(document, PROBLEM_KEYS, where)
    cases = _load_cases(document, path)
    fixed = set(flatten(document.get('set') or {}))
    variables = _variables(document.get('vary'), where, fixed, set(cases.columns))
    objective = _objective(document, where)
    constraints = _constraints(document.get('constraints'), where)
    detuning = _detuning(document.get('detuning'), where)
    seed = _integer(document.get('seed', DEFAULT_SEED), f'{where}seed: ', 0)
    popsize = _integer(document.get('popsize', DEFAULT_POPSIZE), f'{where}popsize: ', 5)
    budget = _integer(document.get('budget', DEFAULT_BUDGET), f'{where}budget: ', 1)
    population = popsize * len(variables)
    if budget < population:
        raise ConfigError(f'{where}budget: {budget} is less than one generation of the '
                          f'differential evolution (popsize {popsize} x {len(variables)} '
                          f'variables = {population} designs): allowed is >= {population}')
    attractors = _attractors(document.get('attractors'), f'{where}attractors: ')
    if attractors and 'initial.state' in cases.columns:
        raise ConfigError(f'{where}attractors: the runs start from the attractor grid, so '
                          '`over` cannot give initial.state too: remove one')
    tol = parse_number(document.get('tol', 0.0), f'{where}tol: ',
                       'a finite number >= 0 (0: use the whole budget)')
    if tol < 0:
        raise ConfigError(f'{where}tol: {tol:g} is invalid: allowed is a number >= 0')
    problem = Problem(path=path, base=cases.base, common=cases.common, variables=variables,
                      load_cases=cases.runs, case_columns=cases.columns, detuning=detuning,
                      objective=objective, constraints=constraints,
                      duration=cases.duration, steady_periods=cases.steady_periods,
                      seed=seed, budget=budget, popsize=popsize, tol=tol,
                      title=cases.title, attractors=attractors)
    _check_extremes(problem, where)
    return problem


# What the sweep's reader says about its keys, and what they are called here.
_SWEEP_WORDS = (('vary', 'over'), ('`vary`', '`over`'), ('run ', 'load case '))


def _load_cases(document: Mapping[str, Any], path: Path) -> Sweep:
    """Read base, set, duration, steady_periods and ``over`` with the sweep's reader."""
    shared = {key: document[key] for key in ('base', 'title', 'set', 'duration',
                                             'steady_periods') if key in document}
    if document.get('over') is not None:
        shared['vary'] = document['over']
    # One empty set: without `over` the base is the one load case.
    shared['sets'] = [{}]
    try:
        return parse_sweep(shared, path=path)
    except ConfigError as exc:
        message = str(exc)
        where = f'{path}: '
        if message.startswith(where):
            rest = message[len(where):]
            for theirs, ours in _SWEEP_WORDS:
                if rest.startswith(theirs):
                    rest = ours + rest[len(theirs):]
            rest = rest.replace('(vary takes', '(over takes').replace(
                'and in `vary`', 'and in `over`')
            message = where + rest
        raise ConfigError(message) from None


def _variables(vary: Any, where: str, fixed: set[str],
               over: set[str]) -> tuple[Variable, ...]:
    if not isinstance(vary, Mapping) or not vary:
        raise ConfigError(f'{where}vary: expected a mapping of design variables to bounds '
                          f'[low, high], e.g. absorber.mass_ratio: [0.02, 0.1], got '
                          f'{quote(vary)}')
    variables = []
    for raw, bounds in vary.items():
        key = f'{where}vary.{raw}: '
        name = parse_name(raw, key)
        declared = spec(name)
        if declared.kind != 'float':
            raise ConfigError(f'{key}a design variable is a number; {name} is '
                              f'{declared.allowed()}: put it in `set` or `over`')
        if name in fixed:
            raise ConfigError(f'{key}{name} is both in `set` and in `vary`; the value in '
                              '`set` would never be used: remove one')
        if name in over:
            raise ConfigError(f'{key}{name} is both a design variable and a load case '
                              'parameter (`over`): remove one')
        variables.append(Variable(name, *parse_bounds(name, bounds, key)))
    return tuple(variables)


def _metric(value: Any, key: str) -> str:
    if value not in METRIC_NAMES:
        raise ConfigError(f'{key}unknown metric {quote(value)}'
                          f'{suggest(str(value), METRIC_NAMES)}; the metrics of simulate '
                          f'are {", ".join(METRIC_NAMES)}')
    return str(value)


def _reduce(value: Any, key: str) -> str:
    if value not in REDUCES:
        raise ConfigError(f'{key}reduce: {quote(value)} is invalid: allowed is '
                          f'{", ".join(REDUCES)} (over the load cases)')
    return str(value)


def _objective(document: Mapping[str, Any], where: str) -> Goal:
    senses = [s for s in ('minimize', 'maximize') if document.get(s) is not None]
    if len(senses) != 1:
        raise ConfigError(f'{where}give exactly one of minimize and maximize, e.g. '
                          'minimize: {metric: a_ss, reduce: max}')
    sense = senses[0]
    entry = document[sense]
    key = f'{where}{sense}: '
    if isinstance(entry, str):
        entry = {'metric': entry}
    if not isinstance(entry, Mapping):
        raise ConfigError(f'{key}expected {{metric: NAME, reduce: max|mean|min}} or a '
                          f'metric name, got {quote(entry)}')
    for k in entry:
        if k not in GOAL_KEYS:
            raise ConfigError(f'{key}unknown key {k!r}{suggest(str(k), GOAL_KEYS)}; '
                              f'allowed are {", ".join(GOAL_KEYS)}')
    if 'metric' not in entry:
        raise ConfigError(f'{key}metric: missing (one of {", ".join(METRIC_NAMES)})')
    metric = _metric(entry['metric'], f'{key}metric: ')
    # The worst case by default: the largest value to minimize, the smallest to maximize.
    worst = 'max' if sense == 'minimize' else 'min'
    return Goal(metric, _reduce(entry.get('reduce', worst), key), sense)


def _constraints(entries: Any, where: str) -> tuple[Constraint, ...]:
    if entries is None:
        return ()
    if not isinstance(entries, Mapping):
        raise ConfigError(f'{where}constraints: expected a mapping of metrics to limits, '
                          f'e.g. impact_speed_max: {{max: 6.0}}, got {quote(entries)}')
    constraints = []
    for metric, entry in entries.items():
        key = f'{where}constraints.{metric}: '
        metric = _metric(metric, key)
        if not isinstance(entry, Mapping):
            raise ConfigError(f'{key}expected {{max: LIMIT}} and/or {{min: LIMIT}} (and '
                              f'reduce), got {quote(entry)}')
        for k in entry:
            if k not in CONSTRAINT_KEYS:
                raise ConfigError(f'{key}unknown key {k!r}'
                                  f'{suggest(str(k), CONSTRAINT_KEYS)}; allowed are '
                                  f'{", ".join(CONSTRAINT_KEYS)}')
        if entry.get('max') is None and entry.get('min') is None:
            raise ConfigError(f'{key}give a limit: max, min or both')
        high = (None if entry.get('max') is None
                else parse_number(entry['max'], f'{key}max: ', 'a finite number'))
        low = (None if entry.get('min') is None
               else parse_number(entry['min'], f'{key}min: ', 'a finite number'))
        if low is not None and high is not None and low > high:
            raise ConfigError(f'{key}min {low:g} > max {high:g}: no value satisfies both')
        # The worst case by default: the largest value under a max, the smallest over a min.
        worst = 'max' if high is not None else 'min'
        constraints.append(Constraint(metric, _reduce(entry.get('reduce', worst), key),
                                      low, high))
    return tuple(constraints)


def _detuning(entries: Any, where: str) -> dict[str, float]:
    if entries is None:
        return {}
    if not isinstance(entries, Mapping) or not entries:
        raise ConfigError(f'{where}detuning: expected a mapping of parameters to relative '
                          f'detunings, e.g. structure.natural_frequency: 0.05, got '
                          f'{quote(entries)}')
    detuning = {}
    for name, fraction in entries.items():
        key = f'{where}detuning.{name}: '
        name = parse_name(name, key, key='detuning')
        if spec(name).kind != 'float':
            raise ConfigError(f'{key}only a number can be detuned; {name} is '
                              f'{spec(name).allowed()}')
        value = parse_number(fraction, key, 'a fraction 0 < d < 1 (0.05 = 5 %)')
        if not 0.0 < value < 1.0:
            raise ConfigError(f'{key}{value:g} is invalid: allowed is a fraction 0 < d < 1 '
                              '(0.05 = 5 %)')
        detuning[name] = value
    return detuning


def _attractors(value: Any, where: str) -> int:
    """Check ``attractors: N``: a square k x k >= 4 (the grid of initial states); None: 0."""
    if value is None:
        return 0
    side = math.isqrt(value) if isinstance(value, int) and value > 0 else 0
    if isinstance(value, bool) or not 2 <= side <= MAX_ATTRACTOR_GRID or side * side != value:
        raise ConfigError(f'{where}{quote(value)} is invalid: allowed is a square k x k of '
                          f'initial states, 2 <= k <= {MAX_ATTRACTOR_GRID} (the attractor '
                          "scan's k x k grid), e.g. 9, 16 or 25")
    return int(value)


def _integer(value: Any, where: str, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ConfigError(f'{where}{quote(value)} is invalid: allowed is an integer >= {low}')
    return value


def _check_extremes(problem: Problem, where: str) -> None:
    """
    Check the runs of the corner designs, all variables low and all high, detuned too.

    A run that is invalid there (a detuned restitution above 1, a pendulum start the
    bounds forbid) is refused now rather than reported as a failed design later.
    """
    for design in (tuple(v.low for v in problem.variables),
                   tuple(v.high for v in problem.variables)):
        for values in problem.run_values(design):
            try:
                Params(values)
            except ConfigError as exc:
                label = ', '.join(f'{v.name} = {x:g}'
                                  for v, x in zip(problem.variables, design))
                detuned = (' with ' + ', '.join(f'{name} detuned by +-{d:.3g}'
                                                for name, d in problem.detuning.items())
                           if problem.detuning else '')
                raise ConfigError(f'{where}the design {label}{detuned} gives an invalid '
                                  f'run: {exc}') from None


def _jsonable(value: Any) -> Any:
    if isinstance(value, tuple):
        return list(value)
    if isinstance(value, float) and not math.isfinite(value):
        return repr(value)
    return value


def plan(problem: Problem) -> str:
    """Say in a few lines what an optimization would do (for ``--check``)."""
    cases = len(problem.load_cases)
    lines = [f'{problem.path}: {problem.objective.sense} {problem.objective.column} over '
             f'{cases} load case{"s" if cases != 1 else ""}'
             + (f' x {len(problem.detuned)} detunings' if problem.detuning else '')
             + (f' x {problem.attractors} initial states' if problem.attractors else '')
             + f' = {problem.runs_per_design} runs of {problem.duration:g} s per design']
    if problem.base is not None:
        lines.append(f'  base: {problem.base}')
    for variable in problem.variables:
        lines.append(f'  vary {variable.name} in [{variable.low:g}, {variable.high:g}]')
    for name in problem.case_columns:
        values = list(dict.fromkeys(run.values[problem.case_columns.index(name)]
                                    for run in problem.load_cases))
        lines.append(f'  over {name}: {len(values)} values from {values[0]} to '
                     f'{values[-1]}')
    for name, d in problem.detuning.items():
        lines.append(f'  detuning {name}: x {1 - d:g}, 1, {1 + d:g}')
    if problem.attractors:
        side = math.isqrt(problem.attractors)
        lines.append(f'  attractors: every run from {problem.attractors} initial states (the '
                     f"attractor scan's {side} x {side} grid), judged by the worst")
    for constraint in problem.constraints:
        lines.append(f'  subject to {constraint.describe()}')
    generations = problem.budget // problem.population
    lines.append(f'  differential evolution: seed {problem.seed}, {generations} generations '
                 f'of {problem.population} designs = {generations * problem.population} '
                 f'designs (budget {problem.budget}), '
                 f'{generations * problem.population * problem.runs_per_design} runs')
    return '\n'.join(lines)

"""
The parameters of a run: one frozen, typed, validated object.

Every program (the node, ``simulate``, ``sweep``, ``review``) reads the same names, the
ones of docs/parameters.md, from the same ROS 2 parameter file format::

    pendimpact_sim:
      ros__parameters:
        structure:
          natural_frequency: 1.5   # rad/s
        absorber:
          type: single

The table :data:`SPECS` is the single declaration of every parameter: its type,
default, unit, allowed range and whether it may change while the node runs. The node
builds its ROS parameter descriptors from it; :class:`Params` validates against it.

Values are SI. The equations of motion are written per unit main mass (the paper's
scaling), so with ``structure.mass = 1`` the numbers are the paper's.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from pathlib import Path
import types
from typing import Any, Iterable, Mapping, Sequence

from pendimpact_ros.core import yaml_files
from pendimpact_ros.core.errors import ConfigError
from pendimpact_ros.core.param_files import read_sections, ROS_NODE_PARAMETERS
from pendimpact_ros.core.yaml_files import LIMITS_PAGE, MAX_LIST_LENGTH, quote
import yaml

#: The node name under which parameter files keep their values.
NODE_NAME = 'pendimpact_sim'

#: Most runs one sweep file may ask for (the product of its ``vary`` lists and ranges
#: and its ``sets``): at a second a run, a day and more on two cores.
MAX_RUNS = 100_000

ABSORBER_TYPES = ('none', 'single', 'double', 'classical')
FORMULATIONS = ('exact', 'paper')
INTEGRATORS = ('event', 'euler')
CONTACT_MODELS = ('rigid', 'hunt_crossley', 'kelvin_voigt')
DAMPING_MODELS = ('flores', 'lankarani_nikravesh', 'gonthier')
RERUN_MODES = ('off', 'spawn', 'connect', 'serve', 'save')


@dataclasses.dataclass(frozen=True)
class ParamSpec:
    """
    Declaration of one parameter.

    Attributes
    ----------
    name
        Dotted name, e.g. ``'absorber.mass_ratio'``.
    kind
        One of ``'float'``, ``'int'``, ``'bool'``, ``'str'``, ``'float[]'``.
    default
        Value used when a file does not set it.
    unit
        SI unit, or ``'-'`` for dimensionless and flags.
    description
        One line for ``--help``, parameter descriptors and docs/parameters.md.
    low, high
        Bounds for numbers (None: unbounded on that side).
    low_open, high_open
        True where the bound itself is not allowed.
    choices
        Allowed values of a string parameter.
    length
        Required length of a ``'float[]'`` parameter.
    read_only
        True for structural parameters, which cannot change while the node runs.

    """

    name: str
    kind: str
    default: Any
    unit: str
    description: str
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    choices: tuple[str, ...] = ()
    length: int | None = None
    read_only: bool = False

    def allowed(self) -> str:
        """Describe the allowed values in words, for error messages."""
        if self.choices:
            return 'one of ' + ', '.join(repr(c) for c in self.choices)
        if self.kind == 'bool':
            return 'true or false'
        if self.kind == 'str':
            return 'a string'
        if self.kind == 'float[]':
            return f'a list of {self.length} finite numbers'
        lo = '(' if self.low_open else '['
        hi = ')' if self.high_open else ']'
        a = '-inf' if self.low is None else _fmt(self.low)
        b = 'inf' if self.high is None else _fmt(self.high)
        what = 'an integer' if self.kind == 'int' else 'a finite number'
        return f'{what} in {lo}{a}, {b}{hi}'

    def check(self, value: Any) -> Any:
        """Return ``value`` converted to this parameter's type, or raise ConfigError."""
        if self.kind == 'float':
            number = _as_float(value)
            if number is None or not math.isfinite(number) or not self._in_range(number):
                raise self._error(value)
            return number
        if self.kind == 'int':
            if isinstance(value, bool) or not isinstance(value, int):
                raise self._error(value)
            if not self._in_range(float(value)):
                raise self._error(value)
            return int(value)
        if self.kind == 'bool':
            if not isinstance(value, bool):
                raise self._error(value)
            return value
        if self.kind == 'str':
            if not isinstance(value, str) or (self.choices and value not in self.choices):
                raise self._error(value)
            return value
        if self.kind == 'float[]':
            if isinstance(value, (str, bytes)) or not isinstance(value, Sequence):
                raise self._error(value)
            numbers = [_as_float(v) for v in value]
            if (self.length is not None and len(numbers) != self.length) or any(
                    n is None or not math.isfinite(n) for n in numbers):
                raise self._error(value)
            return tuple(float(n) for n in numbers if n is not None)
        raise AssertionError(f'unknown parameter kind {self.kind!r}')

    def _in_range(self, number: float) -> bool:
        if self.low is not None:
            if number < self.low or (self.low_open and number == self.low):
                return False
        if self.high is not None:
            if number > self.high or (self.high_open and number == self.high):
                return False
        return True

    def _error(self, value: Any) -> ConfigError:
        message = f'{self.name} = {quote(value)} is invalid: allowed is {self.allowed()}'
        if self.kind == 'str' and isinstance(value, bool):
            # ROS 2's parser reads a bare off/on/yes/no/y/n as a boolean too, and a
            # string parameter refuses a boolean there as well: the word needs quotes.
            word = next((c for c in self.choices if c in ('off', 'on')), 'off')
            message += (f' (a bare off, on, yes, no, y or n is a boolean in YAML, for ROS 2 '
                        f"too: quote the word, e.g. {self.name}: '{word}')")
        return ConfigError(message)


def _fmt(number: float) -> str:
    return f'{number:g}'


def _as_float(value: Any) -> float | None:
    # An integer is accepted where a float is expected (ROS users write `mass: 1`);
    # a bool is not, although Python would let it pass as an int.
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    return float(value)


_HALF_PI = math.pi / 2

#: Every parameter, in the order of docs/parameters.md (which is printed from this table).
SPECS: tuple[ParamSpec, ...] = (
    ParamSpec('structure.mass', 'float', 1.0, 'kg',
              'main mass m1; the equations are per unit m1', low=0.0, low_open=True,
              high=1e9),
    ParamSpec('structure.natural_frequency', 'float', 1.5, 'rad/s',
              'natural frequency lambda = sqrt(k/m1) of the bare structure',
              low=0.0, low_open=True, high=1e4),
    ParamSpec('structure.damping', 'float', 0.1, '1/s',
              'viscous damping b = d/m1 of the structure', low=0.0, high=1e4),
    ParamSpec('excitation.amplitude', 'float', 0.5, 'N',
              'amplitude P0 of the harmonic force P0 sin(theta) on the main mass',
              low=0.0, high=1e12),
    ParamSpec('excitation.frequency', 'float', 1.5, 'rad/s',
              'excitation frequency Omega; the phase theta is integrated (dtheta/dt = '
              'Omega) so a change keeps the force continuous', low=0.0, low_open=True,
              high=1e4),
    ParamSpec('absorber.type', 'str', 'single', '-',
              'none (bare structure), single (one stop at the vertical), double (stops '
              'at +-alpha) or classical (a mass in a cavity of half-width c)',
              choices=ABSORBER_TYPES, read_only=True),
    ParamSpec('absorber.mass_ratio', 'float', 0.04, '-',
              'mass ratio mu = m2/m1 of the absorber', low=0.0, low_open=True, high=10.0),
    ParamSpec('absorber.restitution', 'float', 0.6, '-',
              'coefficient of restitution r of every impact', low=0.0, high=1.0),
    ParamSpec('absorber.pendulum_frequency', 'float', 0.75, 'rad/s',
              'pendulum frequency omega = sqrt(g/l); sets the length l = g/omega^2',
              low=0.0, low_open=True, high=1e4),
    ParamSpec('absorber.clearance_angle', 'float', 0.1, 'rad',
              'half clearance alpha of the double stop (tan alpha = c/l)',
              low=0.0, low_open=True, high=_HALF_PI, high_open=True),
    ParamSpec('absorber.gap', 'float', 1.0, 'm',
              'classical absorber: distance c from the centre of the cavity to each wall',
              low=0.0, low_open=True, high=1e6),
    ParamSpec('model.gravity', 'float', 9.81, 'm/s^2', 'gravitational acceleration g',
              low=0.0, low_open=True, high=1e3, read_only=True),
    ParamSpec('model.formulation', 'str', 'exact', '-',
              'exact (Lagrange, (m1+m2) on x) or paper (the paper eqs. (1)/(5): m1 on x)',
              choices=FORMULATIONS, read_only=True),
    ParamSpec('model.integrator', 'str', 'event', '-',
              'event (embedded Runge-Kutta 8(5,3), located impacts, persistent contact) or '
              "euler (the paper's explicit Euler scheme, eq. (7))",
              choices=INTEGRATORS, read_only=True),
    ParamSpec('model.rtol', 'float', 1e-9, '-',
              'relative error tolerance per step of the event integrator',
              low=1e-14, high=1e-2, read_only=True),
    ParamSpec('model.atol', 'float', 1e-12, 'm, rad, m/s, rad/s',
              'absolute error tolerance per step of the event integrator (the relative '
              "one applies to each coordinate's amplitude so far)",
              low=1e-16, high=1e-2, read_only=True),
    ParamSpec('model.euler_step', 'float', 1e-3, 's',
              'time step of the euler integrator', low=0.0, low_open=True, high=0.1,
              read_only=True),
    ParamSpec('model.contact', 'str', 'rigid', '-',
              'the stops: rigid (Newton impacts with restitution r), hunt_crossley (a force '
              'k d^n (1 + D dd/v-) at the contact point, D from r) or kelvin_voigt (k d + c dd, '
              'c from r, never tensile); see docs/contact.md', choices=CONTACT_MODELS,
              read_only=True),
    ParamSpec('contact.stiffness', 'float', 1e10, 'N/m^n',
              'stiffness k of a compliant contact at the contact point: N/m^n for '
              "hunt_crossley (1e10: steel on steel for the paper's 40 g bob), N/m for "
              'kelvin_voigt', low=0.0, low_open=True, high=1e15),
    ParamSpec('contact.exponent', 'float', 1.5, '-',
              'exponent n of hunt_crossley (1.5: Hertz); kelvin_voigt is linear (n = 1)',
              low=1.0, high=3.0),
    ParamSpec('contact.damping_model', 'str', 'flores', '-',
              'relation of the hunt_crossley damping D to absorber.restitution r: flores '
              '(8(1-r)/(5r), Flores et al. 2011), lankarani_nikravesh (3(1-r^2)/4, 1990) or '
              'gonthier ((1-r^2)/r, Gonthier et al. 2004)', choices=DAMPING_MODELS),
    ParamSpec('initial.state', 'float[]', (0.0, 0.0, 0.0, 0.0), 'm, m/s, rad or m, rad/s or m/s',
              'initial (x, dx/dt, s, ds/dt); s is the pendulum angle or the position of the '
              'classical impactor relative to the main mass', length=4),
    ParamSpec('external_force.timeout', 'float', 0.5, 's',
              'an external_force message is held this long (0 = until the next one)',
              low=0.0, high=1e6),
    ParamSpec('sim.real_time_factor', 'float', 1.0, '-',
              'simulated seconds per wall second (0 = as fast as possible)',
              low=0.0, high=100.0),
    ParamSpec('sim.publish_rate', 'float', 100.0, 'Hz',
              'rate of joint_states and main_mass/accel, in simulated time',
              low=0.0, low_open=True, high=10000.0, read_only=True),
    ParamSpec('sim.publish_clock', 'bool', True, '-', 'publish simulated time on /clock'),
    ParamSpec('sim.start_paused', 'bool', False, '-', 'start paused (resume with ~/pause)',
              read_only=True),
    ParamSpec('record.path', 'str', '', '-', 'MCAP file to record to (empty = off)',
              read_only=True),
    ParamSpec('record.overwrite', 'bool', False, '-',
              'allow record.path to replace an existing file', read_only=True),
    ParamSpec('record.max_size', 'int', 0, 'B',
              'split the log: a new file NAME_N.mcap once one holds this many bytes (0 = no '
              'split)', low=0, high=1e15, read_only=True),
    ParamSpec('record.max_duration', 'float', 0.0, 's',
              'split the log: a new file NAME_N.mcap after this much simulated time in one '
              '(0 = no split)', low=0.0, high=1e9, read_only=True),
    ParamSpec('rerun.mode', 'str', 'off', '-', 'live Rerun view: off, spawn, connect, serve '
              'or save', choices=RERUN_MODES, read_only=True),
    ParamSpec('rerun.url', 'str', '', '-', 'viewer address for rerun.mode connect (empty = '
              'the Rerun default); bind address for serve (empty = loopback)',
              read_only=True),
    ParamSpec('rerun.path', 'str', '', '-', '.rrd file for rerun.mode save', read_only=True),
)

SPEC_BY_NAME: dict[str, ParamSpec] = {spec.name: spec for spec in SPECS}

#: Sections of the program that runs the simulation rather than of the mechanism: an
#: offline run ignores them, a live sweep cannot set them, so a sweep file may not either.
NODE_ONLY_PREFIXES = ('sim.', 'record.', 'rerun.', 'external_force.')

#: Parameters a running simulation cannot change because they decide what is simulated:
#: the read-only parameters of the mechanism (``absorber.type``, ``model.*``).
STRUCTURAL = tuple(spec.name for spec in SPECS
                   if spec.read_only and not spec.name.startswith(NODE_ONLY_PREFIXES))


def spec(name: str) -> ParamSpec:
    """Return the declaration of parameter ``name``, or raise ConfigError."""
    try:
        return SPEC_BY_NAME[name]
    except KeyError:
        raise ConfigError(unknown_name_message(name)) from None


def unknown_name_message(name: str, where: str = '') -> str:
    """Say that ``name`` is not a parameter, suggesting the nearest valid one."""
    if len(name) > yaml_files.QUOTE_CHARS:
        return f'{where}unknown parameter {quote(name)}'
    close = difflib.get_close_matches(name, SPEC_BY_NAME, n=1, cutoff=0.6)
    if not close:
        # A misspelt section still usually keeps its leaf name.
        leaf = name.rsplit('.', 1)[-1]
        close = [n for n in SPEC_BY_NAME if n.rsplit('.', 1)[-1] == leaf][:1]
    hint = f'; did you mean {close[0]!r}?' if close else ''
    return f'{where}unknown parameter {quote(name)}{hint}'


def check_declared(names: Iterable[str]) -> None:
    """
    Raise ConfigError for a name that is neither in SPECS nor one of ROS_NODE_PARAMETERS.

    For the node's parameter sets: rclpy refuses a set of an undeclared parameter, but
    not of one named '' (its check tests the names for truth), which would then stay
    declared on the node for good.
    """
    for name in names:
        if name not in SPEC_BY_NAME and name not in ROS_NODE_PARAMETERS:
            raise ConfigError(unknown_name_message(name) if name else
                              'a parameter name is empty: the node declares none such')


@dataclasses.dataclass(frozen=True)
class Params:
    """
    A complete, validated parameter set.

    Build it with :meth:`from_mapping`, :meth:`from_yaml` or :meth:`with_overrides`;
    the constructor alone takes already-flat ``values`` and validates them too.
    Attribute access uses the dotted names: ``params['absorber.mass_ratio']``, or the
    typed shortcuts below for the physical ones.
    """

    values: Mapping[str, Any] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        checked: dict[str, Any] = {}
        for name, value in self.values.items():
            checked[name] = spec(name).check(value)
        complete = {s.name: checked.get(s.name, s.default) for s in SPECS}
        _check_consistency(complete)
        object.__setattr__(self, 'values', types.MappingProxyType(complete))

    def __hash__(self) -> int:
        return hash(tuple(sorted(self.values.items())))

    # -- construction -------------------------------------------------------------

    @classmethod
    def from_mapping(cls, mapping: Mapping[str, Any], *, where: str = '') -> Params:
        """Build from a plain mapping, nested (``{'absorber': {'type': ...}}``) or dotted."""
        return cls(flatten(mapping, where=where))

    @classmethod
    def from_yaml(cls, path: str | Path, *, node_name: str = NODE_NAME) -> Params:
        """Build from a ROS 2 parameter file (``NODE: ros__parameters: {...}``)."""
        return cls(read_param_file(path, node_name=node_name))

    def with_overrides(self, overrides: Mapping[str, Any]) -> Params:
        """Return a copy with the given dotted names changed (validated)."""
        merged = dict(self.values)
        merged.update(flatten(overrides))
        return Params(merged)

    # -- access -------------------------------------------------------------------

    def __getitem__(self, name: str) -> Any:
        try:
            return self.values[name]
        except KeyError:
            raise ConfigError(unknown_name_message(name)) from None

    def to_flat(self) -> dict[str, Any]:
        """Return every parameter as ``{dotted name: value}`` (lists for arrays)."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in self.values.items()}

    def to_nested(self) -> dict[str, Any]:
        """Return the parameters as nested mappings, the layout of a parameter file."""
        nested: dict[str, Any] = {}
        for name, value in self.to_flat().items():
            node = nested
            *sections, leaf = name.split('.')
            for section in sections:
                node = node.setdefault(section, {})
            node[leaf] = value
        return nested

    def to_yaml(self, node_name: str = NODE_NAME) -> str:
        """Return a ROS 2 parameter file holding every parameter."""
        return str(yaml.safe_dump({node_name: {'ros__parameters': self.to_nested()}},
                                  sort_keys=False))

    @property
    def absorber_type(self) -> str:
        """One of ``ABSORBER_TYPES``."""
        return str(self.values['absorber.type'])

    @property
    def pendulum_length(self) -> float:
        """Pendulum length l = g / omega^2 [m]."""
        omega = float(self.values['absorber.pendulum_frequency'])
        return float(self.values['model.gravity']) / (omega * omega)

    @property
    def excitation_period(self) -> float:
        """Period 2 pi / Omega of the excitation [s]."""
        return 2.0 * math.pi / float(self.values['excitation.frequency'])


def _check_consistency(v: Mapping[str, Any]) -> None:
    """Check what no single parameter can check alone."""
    kind = v['absorber.type']
    _, _, s0, sd0 = v['initial.state']       # finite: the array's own check saw to it
    state = f'initial.state = {quote(list(v["initial.state"]))} is invalid: '
    if kind == 'single' and not 0.0 <= s0 <= 2.0 * math.pi:
        raise ConfigError(
            f'{state}the single stop needs the pendulum angle 0 <= s <= 2 pi (the stop is '
            f'at the vertical), got {s0:g}')
    # |s| <= alpha < pi/2 keeps the double stop's pendulum below the horizontal too.
    if kind == 'double' and abs(s0) > v['absorber.clearance_angle']:
        raise ConfigError(
            f'{state}the double stop needs |s| <= absorber.clearance_angle = '
            f'{v["absorber.clearance_angle"]:g} rad, got {s0:g}')
    if kind == 'classical' and abs(s0) > v['absorber.gap']:
        raise ConfigError(
            f'{state}the classical absorber needs |y| <= absorber.gap = '
            f'{v["absorber.gap"]:g} m, got {s0:g}')
    if kind == 'none' and (s0 != 0.0 or sd0 != 0.0):
        raise ConfigError(
            f'{state}absorber.type none has no absorber coordinate, so s and ds/dt must be 0')
    _check_contact(v)
    if (v['model.formulation'] == 'paper' and kind in ('single', 'double')
            and v['absorber.mass_ratio'] >= 1.0):
        # The paper's mass matrix [[1, mu l cos], [mu l cos, mu l^2]] is singular at
        # mu cos^2(phi) = 1: its equations only make sense for a light pendulum.
        raise ConfigError(
            f'absorber.mass_ratio = {v["absorber.mass_ratio"]!r} is invalid with '
            "model.formulation 'paper': allowed is a number in (0, 1) (the paper's mass "
            'matrix is singular at mu >= 1)')


def _check_contact(v: Mapping[str, Any]) -> None:
    contact = v['model.contact']
    if contact == 'rigid':
        return
    if v['model.integrator'] == 'euler':
        raise ConfigError(
            f"model.contact = {contact!r} is invalid with model.integrator 'euler': allowed "
            "is 'rigid' (the paper's Euler scheme has rigid impacts only)")
    r = v['absorber.restitution']
    diverges = contact == 'kelvin_voigt' or v['contact.damping_model'] != 'lankarani_nikravesh'
    if r == 0.0 and diverges:
        what = ('kelvin_voigt' if contact == 'kelvin_voigt'
                else f'hunt_crossley with contact.damping_model {v["contact.damping_model"]!r}')
        raise ConfigError(
            f'absorber.restitution = 0 is invalid with {what}: allowed is a number in (0, 1] '
            '(its damping grows without bound as r goes to 0)')


# -- files and overrides ------------------------------------------------------------


def yaml_load(text: str) -> Any:
    """
    Parse YAML as the programs read parameter and sweep files (yaml_files.parse).

    Raises ConfigError for a key given twice or a limit passed, yaml.YAMLError for
    invalid YAML.
    """
    return yaml_files.parse(text)


def flatten(mapping: Mapping[str, Any], *, where: str = '',
            unknown: list[str] | None = None) -> dict[str, Any]:
    """
    Turn nested and dotted keys into ``{dotted name: value}``.

    An unknown name raises ConfigError (with the nearest valid one), or, when an
    ``unknown`` list is given, is appended to it and left out.
    """
    if not isinstance(mapping, Mapping):
        raise ConfigError(f'{where}expected a mapping of parameters, got {quote(mapping)}')
    flat: dict[str, Any] = {}

    def walk(prefix: str, node: Mapping[str, Any]) -> None:
        for key, value in node.items():
            name = f'{prefix}{key}'
            if name in SPEC_BY_NAME:
                flat[name] = value
            elif isinstance(value, Mapping) and any(
                    n.startswith(name + '.') for n in SPEC_BY_NAME):
                walk(name + '.', value)
            elif unknown is not None:
                unknown.append(name)
            else:
                raise ConfigError(unknown_name_message(name, where))

    walk('', mapping)
    return flat


def read_yaml_file(path: Path, what: str) -> Any:
    """
    Read a YAML file within the limits of yaml_files; errors are ConfigError naming it.

    ``what`` says what the file is, for the message ('parameter file', 'sweep file').
    A sweep file's ``vary`` ranges and run count are bounded here too (see
    :func:`_check_sweep_size`).
    """
    document = yaml_files.read(path, what)
    _check_sweep_size(document, f'{path}: ')
    return document


def _check_sweep_size(document: Any, where: str) -> None:
    """
    Refuse ``vary`` ranges beyond MAX_LIST_LENGTH values and sweeps beyond MAX_RUNS runs.

    A range ``{start, stop, num}`` is a few bytes that expand to ``num`` values, and
    ``vary`` multiplies its entries: the bound on lists has to apply before anything
    expands them, which is why it is checked as the file is read.
    """
    if not isinstance(document, Mapping):
        return
    sets = document.get('sets')
    runs = len(sets) if isinstance(sets, list) and sets else 1
    vary = document.get('vary')
    for name, entry in (vary.items() if isinstance(vary, Mapping) else ()):
        count = len(entry) if isinstance(entry, list) else 1
        if isinstance(entry, Mapping):
            num = entry.get('num')
            if isinstance(num, int) and not isinstance(num, bool) and num > MAX_LIST_LENGTH:
                raise ConfigError(
                    f'{where}vary.{str(name)[:yaml_files.QUOTE_CHARS]}: num: {num:,} values '
                    f'are beyond the limit of {MAX_LIST_LENGTH:,} per range ({LIMITS_PAGE})')
            count = num if isinstance(num, int) and num > 0 else 1
        runs *= max(count, 1)
        if runs > MAX_RUNS:
            raise ConfigError(f'{where}vary and sets ask for more than {MAX_RUNS:,} runs, '
                              f'the limit of a sweep ({LIMITS_PAGE})')
    if runs > MAX_RUNS:
        raise ConfigError(f'{where}sets ask for more than {MAX_RUNS:,} runs, the limit of '
                          f'a sweep ({LIMITS_PAGE})')


def read_param_file(path: str | Path, *, node_name: str = NODE_NAME, wildcard: bool = True,
                    unknown: list[str] | None = None) -> dict[str, Any]:
    """
    Read a ROS 2 parameter file and return its parameters flat, unvalidated types.

    The file is read as :func:`pendimpact_ros.core.param_files.read_sections` reads it:
    within the limits, under the rules of ROS's own parser, and an empty file is
    refused. The parameters rclpy declares on every node (ROS_NODE_PARAMETERS, which
    ``ros2 param dump`` writes) are left out: offline, they mean nothing.

    Parameters
    ----------
    path
        The file.
    node_name
        The section to read (``NODE:`` or ``/NODE:``).
    wildcard
        Read the ``/**:`` sections too; and if the file has no section for the node by
        its bare name, the one for it in a namespace (``/rig1/NODE:``, as ``ros2 param
        dump`` writes it for a node in a namespace).
    unknown
        If given, the file is read as ROS would read it for a node that has more
        parameters than ours: unknown names are appended here instead of refused, and a
        file without a matching section gives no parameters instead of an error.

    """
    path = Path(path)
    where = f'{path}: '
    sections = read_sections(path)
    names = (node_name, '**') if wildcard else (node_name,)
    chosen = [(name, section) for name, section in sections if name.lstrip('/') in names]
    if not chosen and wildcard:
        chosen = [(name, section) for name, section in sections
                  if name.rsplit('/', 1)[-1] == node_name]
        if len(chosen) > 1:
            raise ConfigError(
                f'{where}{node_name} has sections in several namespaces ('
                + ', '.join(quote(name) for name, _ in chosen[:4])
                + '): keep the one to run')
    # ROS merges the sections that apply in file order, and so does this.
    flat: dict[str, Any] = {}
    for _, section in chosen:
        ours = {k: v for k, v in section.items() if k not in ROS_NODE_PARAMETERS}
        flat.update(flatten(ours, where=where, unknown=unknown))
    if not chosen and unknown is None:
        found = ', '.join(quote(name) for name, _ in sections[:4])
        raise ConfigError(f'{where}no `{node_name}:` (or `/**:`) section with '
                          f'ros__parameters; found {found or "none"}')
    return flat


def parse_override(text: str) -> tuple[str, Any]:
    """Parse ``NAME=VALUE`` (VALUE in YAML syntax: 0.5, true, [0, 0, 0.1, 0], single)."""
    name, sep, raw = text.partition('=')
    name = name.strip()
    if not sep or not name:
        raise ConfigError(f'--set {quote(text)}: expected NAME=VALUE, e.g. '
                          'absorber.restitution=0.6')
    spec(name)
    try:
        value = yaml_load(raw) if raw.strip() else ''
    except yaml.YAMLError:
        value = raw
    if spec(name).kind == 'str' and not isinstance(value, str):
        value = raw.strip()
    return name, value


def parse_overrides(texts: Iterable[str]) -> dict[str, Any]:
    """Parse several ``NAME=VALUE`` strings; later ones win."""
    return dict(parse_override(t) for t in texts)


def load(path: str | Path | None = None, overrides: Iterable[str] = ()) -> Params:
    """Read a parameter file (or the defaults) and apply ``--set`` overrides."""
    base = read_param_file(path) if path is not None else {}
    for name, value in base.items():
        try:
            spec(name).check(value)
        except ConfigError as exc:
            raise ConfigError(f'{path}: {exc}') from None
    base.update(parse_overrides(overrides))
    return Params(base)

"""
The declared parameters: the one table of every parameter's type, default and range.

:data:`SPECS` is the single declaration of every parameter: its type, default, unit,
allowed range and whether it may change while the node runs. The node builds its ROS
parameter descriptors from it, :class:`~pendimpact_ros.core.params.Params` validates
against it and docs/parameters.md is printed from it. :func:`spec` looks one up by its
dotted name, :func:`unknown_name_message` says what a misspelt one is closest to.

Values are SI. The equations of motion are written per unit main mass (the paper's
scaling), so with ``structure.mass = 1`` the numbers are the paper's.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from typing import Any, Iterable, Sequence

from pendimpact_ros.core import yaml_files
from pendimpact_ros.core.errors import ConfigError
from pendimpact_ros.core.param_files import ROS_NODE_PARAMETERS
from pendimpact_ros.core.yaml_files import quote

ABSORBER_TYPES = ('none', 'single', 'double', 'classical')
FORMULATIONS = ('exact', 'paper')
INTEGRATORS = ('event', 'euler')
CONTACT_MODELS = ('rigid', 'hunt_crossley', 'kelvin_voigt')
DAMPING_MODELS = ('flores', 'lankarani_nikravesh', 'gonthier')
RERUN_MODES = ('off', 'spawn', 'connect', 'serve', 'save')
FOXGLOVE_MODES = ('off', 'serve')
#: What the node's services publish on <service>/_service_event (rclpy's introspection).
INTROSPECTION_MODES = ('off', 'metadata', 'contents')
#: What the node does in lockstep when no controller has said step for
#: ``sim.lockstep_timeout``: wait on (hold), or run free on the wall clock until one does.
LOCKSTEP_TIMEOUT_ACTIONS = ('hold', 'run')
LOG_TIMES = ('wall', 'sim')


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
    ParamSpec('joint_commands.topic', 'str', 'joint_commands', '-',
              "ros2_control's topic of sensor_msgs/JointState commands (effort on "
              'main_mass_joint); relative names are in the node namespace; remappable too',
              read_only=True),
    ParamSpec('joint_commands.timeout', 'float', 0.5, 's',
              'a joint command is held this long of simulated time after its stamp, then '
              'the actuator returns to 0 (0 = until the next one)', low=0.0, high=1e6),
    ParamSpec('sim.lockstep', 'bool', False, '-',
              'simulated time advances only when the controller says so: one '
              'sim.publish_rate period per joint_commands message or ~/step call',
              read_only=True),
    ParamSpec('sim.lockstep_timeout', 'float', 1.0, 's',
              'in lockstep, wall time without a joint command or ~/step after which '
              'sim.lockstep_on_timeout applies (0 = wait for ever)', low=0.0, high=1e6),
    ParamSpec('sim.lockstep_on_timeout', 'str', 'hold', '-',
              'in lockstep, after sim.lockstep_timeout without a command: hold (wait on) or '
              'run (free-run at sim.real_time_factor until the next command)',
              choices=LOCKSTEP_TIMEOUT_ACTIONS),
    ParamSpec('sim.real_time_factor', 'float', 1.0, '-',
              'simulated seconds per wall second (0 = as fast as possible)',
              low=0.0, high=100.0),
    ParamSpec('sim.publish_rate', 'float', 100.0, 'Hz',
              'rate of joint_states and main_mass/accel, in simulated time',
              low=0.0, low_open=True, high=10000.0, read_only=True),
    ParamSpec('sim.publish_clock', 'bool', True, '-', 'publish simulated time on /clock'),
    ParamSpec('sim.start_paused', 'bool', False, '-', 'start paused (resume with ~/pause)',
              read_only=True),
    ParamSpec('tf.rate', 'float', 50.0, 'Hz', "rate of the node's /tf, in simulated time: "
              'the first sample at or after each multiple of 1/tf.rate (0 = no /tf)',
              low=0.0, high=10000.0),
    ParamSpec('tf.frame_prefix', 'str', '', '-', 'prefix of every frame on /tf and '
              '/tf_static (and in the log), e.g. rig1/; the URDF keeps the bare link names, '
              "as robot_state_publisher's frame_prefix expects", read_only=True),
    ParamSpec('sim.realtime_priority', 'int', 0, '-',
              'SCHED_FIFO priority of the node process, every thread (0 = normal '
              'scheduling); where not permitted, a warning and normal scheduling', low=0, high=99,
              read_only=True),
    ParamSpec('services.introspection', 'str', 'contents', '-',
              'service events of ~/reset, ~/pause, ~/step on <service>/_service_event: off, '
              'metadata (who and when) or contents (with request and response); a log '
              'records them in full whatever this says', choices=INTROSPECTION_MODES,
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
    ParamSpec('record.log_time', 'str', 'wall', '-', 'log time of the MCAP messages: wall '
              '(the wall-clock time the recording began plus simulated time) or sim '
              '(simulated time from 0); header stamps are simulated time either way',
              choices=LOG_TIMES, read_only=True),
    ParamSpec('rerun.mode', 'str', 'off', '-', 'live Rerun view: off, spawn, connect, serve '
              'or save', choices=RERUN_MODES, read_only=True),
    ParamSpec('rerun.url', 'str', '', '-', 'viewer address for rerun.mode connect (empty = '
              'the Rerun default); bind address for serve (empty = loopback)',
              read_only=True),
    ParamSpec('rerun.path', 'str', '', '-', '.rrd file for rerun.mode save', read_only=True),
    ParamSpec('foxglove.mode', 'str', 'off', '-', 'live Foxglove session: off, or serve (a '
              'Foxglove WebSocket server in the node; docs/foxglove.md)',
              choices=FOXGLOVE_MODES, read_only=True),
    ParamSpec('foxglove.host', 'str', '127.0.0.1', '-', 'address the Foxglove server binds to '
              '(loopback; 0.0.0.0 opens it to every network the machine is on)', read_only=True),
    ParamSpec('foxglove.port', 'int', 8765, '-', 'port of the Foxglove server (0 = a free '
              'one, which the node logs)', low=0, high=65535, read_only=True),
    ParamSpec('foxglove.max_rate', 'float', 100.0, 'Hz',
              'most samples of the state per simulated second sent to the Foxglove app: every '
              'k-th of sim.publish_rate (0 = every sample); the topics and the log keep all',
              low=0.0, high=10000.0, read_only=True),
)

SPEC_BY_NAME: dict[str, ParamSpec] = {spec.name: spec for spec in SPECS}

#: Sections of the program that runs the simulation rather than of the mechanism: an
#: offline run ignores them, a live sweep cannot set them, so a sweep file may not either.
NODE_ONLY_PREFIXES = ('sim.', 'record.', 'rerun.', 'foxglove.', 'external_force.',
                      'joint_commands.', 'tf.', 'services.')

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

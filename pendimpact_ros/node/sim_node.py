"""
The ``sim`` node: the engine in real time, as a ROS 2 virtual test rig.

``ros2 run pendimpact_ros sim --ros-args --params-file config/paper_single.yaml`` starts
node ``pendimpact_sim`` with the interface of docs/node.md (topics, services,
parameters, QoS from :mod:`pendimpact_ros.node.qos`).

How time goes
    One timer on the steady clock. Each tick works out the simulated time due from the
    wall time elapsed since an anchor times ``sim.real_time_factor``, advances the
    :class:`~pendimpact_ros.core.simulator.Simulator` to the last sample time k /
    ``sim.publish_rate`` due, and publishes every sample and every impact it produced,
    each stamped with its own simulated time. Simulated time therefore always rests on
    the sample grid between ticks. A tick that comes late publishes the samples of the
    slots it missed (they are counted as overruns); work is cut into chunks bounded by a
    wall-time budget, so that services and parameter sets stay responsive, and a
    backlog of more than ``MAX_BACKLOG`` wall seconds is dropped by moving the anchor (a
    "slip", counted and reported in diagnostics) rather than carried on for ever.
    ``sim.real_time_factor = 0`` runs as fast as possible, chunk after chunk.

The commands
    Subscription and service callbacks only check their input and queue it; the tick
    applies the queue, in arrival order, at a step boundary before it advances, so all
    mutation of the simulation happens in one place and at the simulated time at which
    the command arrived (simulated time does not move between ticks). Bad input is
    refused with a throttled warning and counted in diagnostics; the simulation goes
    on unchanged.

The parameters
    Every parameter of :data:`~pendimpact_ros.core.params.SPECS` is declared in
    :meth:`SimNode._declare_parameters` with a descriptor (description with unit and
    range, ``floating_point_range``, ``read_only`` for structural ones). A set is checked
    by building the candidate :class:`~pendimpact_ros.core.params.Params` and asking the
    simulator whether it can take it now (``Simulator.check_params``); if not it is
    refused with the reason and nothing changes. An accepted set is queued and applied at
    the next tick. Integers are accepted for float parameters (converted before rclpy's
    type check). The ``excitation`` topic sets the ``excitation.*`` parameters, so
    ``ros2 param get`` always tells what is in force. A parameter file's
    ``pendimpact_sim:`` section applies in any namespace (see ``_declare_parameters``).

The excitation phase
    ``excitation`` takes [amplitude N, frequency rad/s] or [amplitude, frequency,
    phase rad]. The excitation's phase theta is integrated (d theta/dt = Omega), which
    keeps the force continuous through a change of frequency; an offset added to theta
    would be a jump of the force, so a third element cannot mean that. It means *when*:
    the new amplitude and frequency take effect the next time theta reaches that phase
    (mod 2 pi), exactly, between samples if need be. With phase 0 or pi the force is
    continuous through a change of amplitude too, since sin theta = 0 there; with any
    phase the switch happens at a known point of the cycle, which is what a measured
    frequency-response sweep wants. Until then the parameters keep their old values
    (they tell what is in force); a later excitation message replaces a waiting switch.

The external force
    ``external_force`` (geometry_msgs/WrenchStamped, force.x [N]) holds for
    ``external_force.timeout`` s of simulated time after its stamp (0 = until the next
    message); then a watchdog sets it back to 0 at exactly that time. The stamp is read
    as simulated time (a controller with ``use_sim_time:=true`` stamps so); a zero stamp
    means "now". A message older than the timeout, or stamped in the future by more
    than one publish period (a wall-clock stamp), is refused.

A failure
    A non-finite state stops the simulation with an ERROR diagnostic; the node stays
    up and ``~/reset`` recovers. ``~/reset`` restarts the mechanism from
    ``initial.state`` with the excitation phase at 0 and keeps the inputs (the
    excitation parameters, a held external force, a waiting excitation switch). Time
    goes on: the new episode's first sample is the next sample time (no time is
    sampled twice), so stamps only ever increase.

The sinks
    Whatever else consumes the run (an MCAP recorder, a live view) plugs in as a
    :class:`Sink` with :meth:`SimNode.add_sink`: it receives every core ``Output`` with
    the parameters in force and every command received.
"""

from __future__ import annotations

import math
import sys
import time
from typing import Any, Callable, Protocol, Sequence

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped
from pendimpact_ros.cli.common import EXIT_OK, program_name, run_main
from pendimpact_ros.core.errors import ConfigError, IntegrationError, PendimpactError
from pendimpact_ros.core.geometry import robot_description
from pendimpact_ros.core.param_files import check_param_files
from pendimpact_ros.core.params import (
    check_declared, NODE_NAME, Params, ParamSpec, read_param_file, SPEC_BY_NAME, SPECS,
    unknown_name_message)
from pendimpact_ros.core.records import Output
from pendimpact_ros.core.simulator import Simulator, Status
from pendimpact_ros.node import messages as rm
from pendimpact_ros.node import qos
from pendimpact_ros.sinks.factory import open_sinks
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64MultiArray, String
from std_srvs.srv import SetBool, Trigger

TWO_PI = 2.0 * math.pi
NS_PER_S = 1_000_000_000
#: Shortest timer period [s]. Faster rates publish several samples per tick.
MIN_TICK = 1e-3
#: Wall time one tick may spend advancing and publishing before it yields to the
#: executor, so that services and parameter sets are served in between [s].
TICK_BUDGET = 0.01
#: Simulated time advanced by one call to the simulator when catching up or running
#: free [s]; short enough to check the budget often, long enough to amortise the call.
CHUNK = 0.1
#: A backlog larger than this much wall time is dropped (a slip) rather than caught up
#: [s]: after a stall of the process, the rig resumes at real time.
MAX_BACKLOG = 1.0
#: Diagnostics period [s of wall time].
DIAGNOSTICS_PERIOD = 1.0
#: At most one warning a second per kind of refused input.
WARNING_PERIOD = 1.0
#: Largest external force accepted [N]: the bound of excitation.amplitude.
MAX_FORCE = float(SPEC_BY_NAME['excitation.amplitude'].high or math.inf)

#: Parameters rclpy declares on every node, which a parameter file may set as well.
ROS_NODE_PARAMETERS = ('use_sim_time', 'start_type_description_service')


class Sink(Protocol):
    """
    Something that consumes the run as it happens: a recorder, a live view.

    The node calls a sink from its tick, so a sink must not block (buffer and write
    elsewhere if writing is slow). Add sinks with :meth:`SimNode.add_sink` before the
    node spins to receive everything from t = 0. A sink that raises is logged and
    dropped; the simulation goes on.
    """

    def on_output(self, output: Output, params: Params, episode: int) -> None:
        """
        Take one core output: samples at k / ``sim.publish_rate`` and impacts.

        ``params`` were in force for the whole of it; ``episode`` counts resets.
        Outputs arrive in simulated-time order and do not overlap, across resets too.
        """

    def on_command(self, topic: str, message: Any, sim_time: float) -> None:
        """
        Take one command as received, valid or not, before it is checked.

        ``topic`` is the name in docs/node.md (``excitation``,
        ``external_force``, ``~/reset``, ``~/pause``, ``~/step``), ``message`` the
        message or service request, ``sim_time`` [s] the simulated time it arrived at,
        which is also the time it takes effect if valid (``excitation`` with a phase:
        when the phase is reached).
        """

    def close(self) -> None:
        """Finish; the node calls it once, when it shuts down."""

    # A sink may also have on_published(topic, message, sim_time): it then receives what
    # the node publishes besides the core output (/diagnostics), e.g. to record it.


def parameter_descriptor(spec: ParamSpec) -> ParameterDescriptor:
    """Return the ROS descriptor of one parameter: description, unit, range, read-only."""
    allowed = spec.allowed()
    descriptor = ParameterDescriptor(
        description=f'{spec.description} [{spec.unit}]; allowed: {allowed}',
        additional_constraints=allowed, read_only=spec.read_only)
    if spec.kind == 'float' and (spec.low is not None or spec.high is not None):
        # ROS ranges are closed; an open end (mass > 0) is refused by the validation.
        descriptor.floating_point_range = [FloatingPointRange(
            from_value=-math.inf if spec.low is None else float(spec.low),
            to_value=math.inf if spec.high is None else float(spec.high), step=0.0)]
    return descriptor


def ros_value(spec: ParamSpec, value: Any) -> Any:
    """Return a parameter value in the Python type rclpy declares it with."""
    if spec.kind == 'float[]':
        return [float(v) for v in value]
    if spec.kind == 'float':
        return float(value)
    return value


def python_value(value: Any) -> Any:
    """Return an rclpy parameter value as plain Python (arrays as lists)."""
    if isinstance(value, (str, bytes)) or not hasattr(value, '__len__'):
        return value
    return list(value)


def as_declared_type(parameter: Parameter) -> Parameter:
    """Turn an integer (array) given for a float (array) parameter into a float one."""
    spec = SPEC_BY_NAME.get(parameter.name)
    if spec is None:
        return parameter
    if spec.kind == 'float' and parameter.type_ == Parameter.Type.INTEGER:
        return Parameter(parameter.name, Parameter.Type.DOUBLE, float(parameter.value))
    if spec.kind == 'float[]' and parameter.type_ == Parameter.Type.INTEGER_ARRAY:
        return Parameter(parameter.name, Parameter.Type.DOUBLE_ARRAY,
                         [float(v) for v in parameter.value])
    return parameter


def parameter_files(args: Sequence[str]) -> list[str]:
    """Return the ``--params-file`` paths among the ROS arguments of a command line."""
    files: list[str] = []
    inside = expect = False
    for arg in args:
        if expect:
            files.append(arg)
            expect = False
        elif arg == '--ros-args':
            inside = True
        elif arg == '--':
            inside = False
        elif inside and arg == '--params-file':
            expect = True
    return files


def own_section(path: str) -> tuple[dict[str, Any], list[str]]:
    """
    Read the ``pendimpact_sim:`` sections of a ROS 2 parameter file.

    Returns the values of the parameters of SPECS, by dotted name, each checked and
    converted by its spec (ConfigError if one is invalid), and the other names found
    there (except the ones rclpy declares on every node). Other sections, the ``/**``
    wildcard included, are for ROS to apply.
    """
    unknown: list[str] = []
    raw = read_param_file(path, wildcard=False, unknown=unknown)
    values: dict[str, Any] = {}
    for name, value in raw.items():
        try:
            values[name] = SPEC_BY_NAME[name].check(value)
        except ConfigError as exc:
            raise ConfigError(f'{path}: {exc}') from None
    return values, [name for name in unknown if name not in ROS_NODE_PARAMETERS]


def excitation_error(values: Sequence[float]) -> str | None:
    """Say what is wrong with an ``excitation`` command's data, or None."""
    if len(values) not in (2, 3):
        return (f'expected [amplitude N, frequency rad/s] or [amplitude, frequency, '
                f'phase rad], got {len(values)} values')
    if not all(math.isfinite(v) for v in values):
        return f'every value must be finite, got {list(values)}'
    return None


def _excitation_parameters(amplitude: float, frequency: float) -> list[Parameter]:
    """Return the parameter set of an excitation: amplitude [N], frequency [rad/s]."""
    return [Parameter('excitation.amplitude', Parameter.Type.DOUBLE, amplitude),
            Parameter('excitation.frequency', Parameter.Type.DOUBLE, frequency)]


class _Throttle:
    """At most one message per key and period, saying how many were held back."""

    def __init__(self, log: Callable[[str], None], period: float) -> None:
        self._log = log
        self._period = period
        self._last: dict[str, float] = {}
        self._held: dict[str, int] = {}

    def __call__(self, key: str, text: str) -> None:
        now = time.monotonic()
        if now - self._last.get(key, -math.inf) < self._period:
            self._held[key] = self._held.get(key, 0) + 1
            return
        held = self._held.pop(key, 0)
        self._last[key] = now
        self._log(text + (f' ({held} more like it since the last warning)' if held else ''))


class SimNode(Node):
    """
    The simulator node ``pendimpact_sim``.

    Keyword arguments go to :class:`rclpy.node.Node` (``context``, ``namespace``,
    ``parameter_overrides``, ``cli_args``). Raises ConfigError if the parameters given
    are invalid.
    """

    def __init__(self, *, param_files: Sequence[str] = (), **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self._params = self._declare_parameters(
            [*param_files, *parameter_files(kwargs.get('cli_args') or ())])
        params = self._params
        self._rate = float(params['sim.publish_rate'])
        # Compile (or load from numba's cache) the engine before the first tick, so that
        # the first ticks are not late.
        Simulator(params, sample_rate=self._rate).advance_to(2.0 / self._rate)
        self._sim = Simulator(params, sample_rate=self._rate)
        self._sinks: list[Sink] = []
        self._closed = False

        # Queued commands, applied by the tick in arrival order: (kind, value).
        self._queue: list[tuple[str, Any]] = []
        self._paused = bool(params['sim.start_paused'])
        self._fresh_state = True            # the state at the current time is unpublished
        self._k = 0                         # sample index of the simulated time now
        self._chunk = max(1, round(CHUNK * self._rate))
        self._anchor: tuple[int, int] | None = None   # (wall slot [ns], sample index)
        self._previous_slot: int | None = None
        self._force_stamp = 0.0             # simulated time the held force counts from
        self._force_held = False
        self._switch: tuple[float, float, float] | None = None  # amplitude, freq., phase
        self._failure: str | None = None
        self._description = robot_description(params)

        # Counters for diagnostics.
        self._ticks = 0
        self._overruns = 0
        self._backlog_ticks = 0
        self._slips = 0
        self._impacts = 0
        self._rejected_commands = 0
        self._refused_sets = 0
        self._force_timeouts = 0
        self._tick_late_max = 0
        self._diag_wall = time.monotonic()
        self._diag_sim = 0.0
        self._diag_interrupted = False      # paused, reset or failed since the last one

        self._warn = _Throttle(self.get_logger().warning, WARNING_PERIOD)
        self._state = rm.StateMessages(self._sim.params.absorber_type)
        self._clock_msg = ClockMsg()
        self._clock_published = -math.inf
        self._clock_wall = -math.inf

        # Without the default QoS-event handlers on the publishers: each one adds two
        # entities to every wait of the executor, which at 1000 ticks a second costs
        # more than the publishing. (An incompatible subscriber still gets rclpy's
        # warning on its own side; the subscriptions below keep theirs.)
        quiet = PublisherEventCallbacks(use_default_callbacks=False)
        self._pub_joints = self.create_publisher(JointState, 'joint_states', qos.STATE,
                                                 event_callbacks=quiet)
        self._pub_accel = self.create_publisher(Imu, 'main_mass/accel', qos.STATE,
                                                event_callbacks=quiet)
        self._pub_impacts = self.create_publisher(Float64MultiArray, 'impacts', qos.IMPACTS,
                                                  event_callbacks=quiet)
        self._pub_fields = self.create_publisher(String, 'impacts/fields', qos.LATCHED,
                                                 event_callbacks=quiet)
        self._pub_urdf = self.create_publisher(String, 'robot_description', qos.LATCHED,
                                               event_callbacks=quiet)
        self._pub_clock = self.create_publisher(ClockMsg, '/clock', qos.CLOCK,
                                                event_callbacks=quiet)
        self._pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics',
                                               qos.DIAGNOSTICS, event_callbacks=quiet)
        self.create_subscription(Float64MultiArray, 'excitation', self._on_excitation,
                                 qos.COMMANDS)
        self.create_subscription(WrenchStamped, 'external_force', self._on_force,
                                 qos.COMMANDS)
        self.create_service(Trigger, '~/reset', self._on_reset)
        self.create_service(SetBool, '~/pause', self._on_pause)
        self.create_service(Trigger, '~/step', self._on_step)
        self._pub_fields.publish(rm.impact_fields_message())
        self._pub_urdf.publish(String(data=self._description))

        self.add_pre_set_parameters_callback(self._coerce_parameters)
        self.add_on_set_parameters_callback(self._check_parameters)
        self.add_post_set_parameters_callback(self._queue_parameters)

        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._timer = self.create_timer(self._tick_period(), self._tick, clock=self._steady)
        self._log_start()

    # -- parameters ---------------------------------------------------------------

    def _declare_parameters(self, param_files: Sequence[str]) -> Params:
        """
        Declare every parameter of SPECS with its descriptor; return them validated.

        rclpy refuses a parameter file's ``mass: 1`` for a float parameter (its type
        check happens at declaration, before any callback). So each parameter is first
        declared without a type, only to read what the file and ``-p`` gave, then
        declared for good with the validated value in its declared type.

        ROS applies a file's ``pendimpact_sim:`` section only to the node
        /pendimpact_sim, so in a namespace (``-r __ns:=/rig1``) the shipped files would
        silently not apply. The node reads that section of the ``param_files`` itself,
        as the programs without ROS do, and takes it as the defaults: whatever ROS
        applies (a section for the full name or a wildcard, ``-p``) still wins.
        """
        defaults: dict[str, Any] = {}
        for path in param_files:
            values, unknown = own_section(path)
            defaults.update(values)
            for name in unknown:
                self.get_logger().warning(unknown_name_message(name, f'{path}: ') + '; ignored')
            if values and self.get_namespace() != '/':
                self.get_logger().debug(
                    f'{path}: its {NODE_NAME} section applies in namespace '
                    f'{self.get_namespace()} too')
        given: dict[str, Any] = {}
        for spec in SPECS:
            default = defaults.get(spec.name, spec.default)
            declared = self.declare_parameter(spec.name, ros_value(spec, default),
                                              ParameterDescriptor(dynamic_typing=True))
            given[spec.name] = python_value(declared.value)
            self.undeclare_parameter(spec.name)
        params = Params(given)
        for spec in SPECS:
            self.declare_parameter(spec.name, ros_value(spec, params[spec.name]),
                                   parameter_descriptor(spec), ignore_override=True)
        return params

    def _coerce_parameters(self, parameters: list[Parameter]) -> list[Parameter]:
        # Pre-set: runs before rclpy's type check, which would refuse `2` for a double.
        return [as_declared_type(p) for p in parameters]

    def _candidate(self, parameters: Sequence[Parameter]) -> Params:
        check_declared(p.name for p in parameters)
        changes = {p.name: python_value(p.value) for p in parameters
                   if p.name in SPEC_BY_NAME}
        candidate = self._params.with_overrides(changes)
        self._sim.check_params(candidate)
        return candidate

    def _check_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        # On-set: validation only; nothing changes here.
        try:
            self._candidate(parameters)
        except ConfigError as exc:
            self._refused_sets += 1
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _queue_parameters(self, parameters: list[Parameter]) -> None:
        # Post-set: the set is accepted (and `ros2 param get` shows it); the tick applies it.
        self._params = self._candidate(parameters)
        self._queue.append(('params', self._params))

    # -- callbacks: check and queue -----------------------------------------------

    def _on_excitation(self, msg: Float64MultiArray) -> None:
        self._notify('excitation', msg)
        values = list(msg.data)
        error = excitation_error(values)
        if error is None and len(values) == 2:
            result = self.set_parameters_atomically(_excitation_parameters(values[0], values[1]))
            error = None if result.successful else result.reason
            if error is None:
                self._queue.append(('switch', None))
        elif error is None:
            try:
                self._candidate(_excitation_parameters(values[0], values[1]))
            except ConfigError as exc:
                error = str(exc)
            else:
                self._queue.append(('switch', (values[0], values[1], values[2] % TWO_PI)))
        if error is not None:
            self._reject('excitation', error)

    def _on_force(self, msg: WrenchStamped) -> None:
        self._notify('external_force', msg)
        force = msg.wrench.force.x
        now = self._sim.t
        timeout = float(self._params['external_force.timeout'])
        stamp = rm.stamp_seconds(msg.header.stamp)
        if stamp == 0.0:
            stamp = now
        error = None
        if not math.isfinite(force) or abs(force) > MAX_FORCE:
            error = f'force.x = {force!r} is invalid: allowed is a finite number of N in ' \
                    f'[-{MAX_FORCE:g}, {MAX_FORCE:g}]'
        elif timeout > 0.0 and stamp + timeout < now:
            error = (f'the message is stamped {stamp:.6f} s, older than '
                     f'external_force.timeout = {timeout:g} s at simulated time {now:.6f} s')
        elif stamp > now + 1.0 / self._rate:
            error = (f'the message is stamped {stamp:.6f} s, ahead of simulated time '
                     f'{now:.6f} s: stamp with simulated time (use_sim_time:=true) or '
                     'leave the stamp 0')
        if error is not None:
            self._reject('external_force', error)
            return
        self._queue.append(('force', (force, stamp)))

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response
                  ) -> Trigger.Response:
        self._notify('~/reset', request)
        self._queue.append(('reset', None))
        response.success = True
        response.message = (f'episode {self._sim.episode + 1} starts from initial.state '
                            f'at t = {self._sim.t:.9g} s')
        return response

    def _on_pause(self, request: SetBool.Request, response: SetBool.Response
                  ) -> SetBool.Response:
        self._notify('~/pause', request)
        pause = bool(request.data)
        self._queue.append(('pause', pause))
        response.success = True
        response.message = (f'{"paused" if pause else "running"} from t = '
                            f'{self._sim.t:.9g} s')
        return response

    def _on_step(self, request: Trigger.Request, response: Trigger.Response
                 ) -> Trigger.Response:
        self._notify('~/step', request)
        steps = sum(1 for kind, _ in self._queue if kind == 'step')
        if not self._will_be_paused():
            response.success = False
            response.message = 'not paused: call ~/pause with data: true first'
        elif self._failure is not None and not any(k == 'reset' for k, _ in self._queue):
            response.success = False
            response.message = f'the simulation failed ({self._failure}): call ~/reset'
        else:
            self._queue.append(('step', None))
            response.success = True
            response.message = f'stepping to t = {(self._k + steps + 1) / self._rate:.9g} s'
        return response

    def _will_be_paused(self) -> bool:
        paused = self._paused
        for kind, value in self._queue:
            if kind == 'pause':
                paused = value
        return paused

    def _reject(self, topic: str, reason: str) -> None:
        self._rejected_commands += 1
        self._warn(topic, f'{topic}: refused: {reason}')

    def _notify(self, topic: str, message: Any) -> None:
        for sink in list(self._sinks):
            try:
                sink.on_command(topic, message, self._sim.t)
            except Exception as exc:  # noqa: B902 - a broken sink must not stop the rig
                self._drop_sink(sink, exc)

    # -- the tick: apply, advance, publish ----------------------------------------

    def _tick_period(self) -> float:
        rtf = float(self._sim.params['sim.real_time_factor'])
        if rtf == 0.0:
            return MIN_TICK
        return max(MIN_TICK, 1.0 / (self._rate * rtf))

    def _slot(self, now: int) -> int:
        """Return the steady time [ns] of the timer slot this tick stands for."""
        until = self._timer.time_until_next_call()
        if until is None:
            return now
        return now + until - self._timer.timer_period_ns

    def _tick(self) -> None:
        now = time.monotonic_ns()
        slot = self._slot(now)
        self._ticks += 1
        running = self._failure is None and not self._paused
        if running and self._previous_slot is not None and self._sim.params[
                'sim.real_time_factor'] > 0.0:
            # rcl skips the slots a late timer missed and keeps its grid: a gap of more
            # than one period is that many slots without a tick of their own.
            skipped = round((slot - self._previous_slot) / self._timer.timer_period_ns) - 1
            if skipped > 0:
                self._overruns += skipped
        self._previous_slot = slot
        self._tick_late_max = max(self._tick_late_max, now - slot)
        self._apply_queue()
        deadline = now + int(TICK_BUDGET * NS_PER_S)
        if self._fresh_state and self._failure is None:
            self._fresh_state = False
            self._run_to(self._sim.t)
        if self._failure is None and not self._paused:
            self._advance_due(slot, deadline)
        self._publish_clock()
        if time.monotonic() - self._diag_wall >= DIAGNOSTICS_PERIOD:
            self._publish_diagnostics()

    def _advance_due(self, slot: int, deadline: int) -> None:
        rtf = float(self._sim.params['sim.real_time_factor'])
        if rtf == 0.0:
            while self._failure is None and time.monotonic_ns() < deadline:
                self._advance_to_sample(self._k + self._chunk)
            return
        if self._anchor is None:
            self._anchor = (slot, self._k)
        anchor_slot, anchor_k = self._anchor
        samples_per_ns = self._rate * rtf / NS_PER_S
        # 1e-6 of a sample absorbs the round-off of slot * rate, so that a slot that is
        # exactly a sample time counts that sample as due.
        target = anchor_k + math.floor((slot - anchor_slot) * samples_per_ns + 1e-6)
        if target - self._k > MAX_BACKLOG * NS_PER_S * samples_per_ns:
            self._slips += 1
            self._warn('slip', f'{(target - self._k) / (self._rate * rtf):.3f} s behind '
                       'real time: dropped the backlog (real-time factor '
                       f'{rtf:g} is more than this machine can hold)')
            self._anchor = (slot, self._k)
            return
        while self._failure is None and self._k < target:
            self._advance_to_sample(min(target, self._k + self._chunk))
            if time.monotonic_ns() >= deadline:
                break
        if self._k < target:
            self._backlog_ticks += 1

    def _advance_to_sample(self, k: int) -> None:
        if self._run_to(k / self._rate):
            self._k = k

    def _apply_queue(self) -> None:
        queue, self._queue = self._queue, []
        for kind, value in queue:
            if kind == 'params':
                self._apply_params(value)
            elif kind == 'reset':
                self._apply_reset()
            elif kind == 'pause':
                if self._paused and not value:
                    self._anchor = None
                self._paused = value
                self._diag_interrupted = True
            elif kind == 'step':
                if self._paused and self._failure is None:
                    self._advance_to_sample(self._k + 1)
            elif kind == 'force':
                force, stamp = value
                self._sim.set_external_force(force)
                self._force_stamp = stamp
                self._force_held = True
            elif kind == 'switch':
                self._switch = value

    def _apply_params(self, params: Params) -> None:
        old = self._sim.params
        try:
            self._sim.set_params(params)
        except ConfigError as exc:
            # Checked when the set arrived, against the same state; only a reset queued
            # before it can make it fail here. Put back what is in force.
            self.get_logger().error(f'could not apply the parameters set: {exc}')
            changed = [s for s in SPECS if params[s.name] != old[s.name]]
            self._params = old
            self.set_parameters([Parameter(s.name, value=ros_value(s, old[s.name]))
                                 for s in changed])
            return
        if params['sim.real_time_factor'] != old['sim.real_time_factor']:
            self._timer.timer_period_ns = round(self._tick_period() * NS_PER_S)
            self._timer.reset()
            self._anchor = None
            self._previous_slot = None
            self._diag_interrupted = True
        description = robot_description(params)
        if description != self._description:
            self._description = description
            self._pub_urdf.publish(String(data=description))

    def _apply_reset(self) -> None:
        self._diag_interrupted = True
        self._sim.reset()
        self._failure = None
        self._fresh_state = True
        self._anchor = None
        self._k = math.floor(self._sim.t * self._rate + 1e-9)

    def _next_event(self) -> tuple[float, str]:
        """Return the simulated time and kind of the next switch or force timeout."""
        t_force = math.inf
        timeout = float(self._sim.params['external_force.timeout'])
        if self._force_held and timeout > 0.0:
            t_force = max(self._force_stamp + timeout, self._sim.t)
        t_switch = math.inf
        if self._switch is not None:
            omega = self._sim.excitation[1]
            t_switch = self._sim.t + (self._switch[2] - self._sim.phase) % TWO_PI / omega
        if t_switch <= t_force:
            return t_switch, 'switch'
        return t_force, 'force'

    def _run_to(self, t: float) -> bool:
        """Advance to simulated time ``t``, handling the events on the way; False: failed."""
        while True:
            t_event, kind = self._next_event()
            if t_event > t:
                return self._advance(t)
            if not self._advance(t_event):
                return False
            if kind == 'switch':
                self._do_switch()
            else:
                self._sim.set_external_force(0.0)
                self._force_held = False
                self._force_timeouts += 1

    def _do_switch(self) -> None:
        assert self._switch is not None
        amplitude, frequency, _ = self._switch
        self._switch = None
        result = self.set_parameters_atomically(_excitation_parameters(amplitude, frequency))
        if result.successful:
            # The post-set callback queued it; apply it here, at the phase asked for.
            self._apply_queue()
        else:
            self._reject('excitation', result.reason)

    def _advance(self, t: float) -> bool:
        if t < self._sim.t:
            return True
        try:
            output = self._sim.advance_to(t)
        except IntegrationError as exc:
            self._publish(exc.output)  # type: ignore[attr-defined]
            self._fail(str(exc))
            return False
        self._publish(output)
        return True

    def _fail(self, reason: str) -> None:
        self._failure = reason
        self._k = math.floor(self._sim.t * self._rate + 1e-9)
        self.get_logger().error(f'simulation stopped: {reason}; call ~/reset to go on')
        self._publish_diagnostics()

    def _publish(self, output: Output) -> None:
        rows = output.samples.data.tolist()
        if rows:
            fill = self._state.fill
            joints, accel = self._state.joint_state, self._state.imu
            pub_joints, pub_accel = self._pub_joints.publish, self._pub_accel.publish
            for row in rows:
                fill(row)
                pub_joints(joints)
                pub_accel(accel)
        if len(output.impacts):
            self._impacts += len(output.impacts)
            for event in output.impacts:
                self._pub_impacts.publish(rm.impact_message(event))
        for sink in list(self._sinks):
            try:
                sink.on_output(output, self._sim.params, self._sim.episode)
            except Exception as exc:  # noqa: B902 - a broken sink must not stop the rig
                self._drop_sink(sink, exc)

    def _publish_clock(self) -> None:
        if not self._sim.params['sim.publish_clock']:
            return
        t = self._sim.t
        wall = time.monotonic()
        # While time stands still (paused, failed), once a second for late subscribers.
        if t == self._clock_published and wall - self._clock_wall < DIAGNOSTICS_PERIOD:
            return
        rm.set_stamp(self._clock_msg.clock, t)
        self._pub_clock.publish(self._clock_msg)
        self._clock_published = t
        self._clock_wall = wall

    # -- diagnostics --------------------------------------------------------------

    def _publish_diagnostics(self) -> None:
        wall = time.monotonic()
        elapsed = wall - self._diag_wall
        measured = (self._sim.t - self._diag_sim) / elapsed if elapsed > 0.0 else 0.0
        self._diag_wall = wall
        self._diag_sim = self._sim.t
        target = float(self._sim.params['sim.real_time_factor'])
        level, message = DiagnosticStatus.OK, 'running'
        if self._failure is not None:
            level, message = DiagnosticStatus.ERROR, f'failed: {self._failure}'
        elif self._paused:
            message = 'paused'
        elif target > 0.0 and measured < 0.95 * target and not self._diag_interrupted:
            level = DiagnosticStatus.WARN
            message = f'behind real time: real-time factor {measured:.3g} of {target:g}'
        amplitude, frequency = self._sim.excitation
        values = {
            'sim_time': f'{self._sim.t:.9g}',
            'episode': str(self._sim.episode),
            'state': 'failed' if self._failure else 'paused' if self._paused else 'running',
            'real_time_factor_target': f'{target:g}',
            'real_time_factor_measured': f'{measured:.6g}',
            'publish_rate': f'{self._rate:g}',
            'ticks': str(self._ticks),
            'overruns': str(self._overruns),
            'backlog_ticks': str(self._backlog_ticks),
            'slips': str(self._slips),
            'tick_lateness_max_ms': f'{self._tick_late_max / 1e6:.3f}',
            'impacts': str(self._impacts),
            'impacts_episode': str(self._sim.impacts),
            'rejected_commands': str(self._rejected_commands),
            'refused_parameter_sets': str(self._refused_sets),
            'external_force': f'{self._sim.external_force:g}',
            'external_force_timeouts': str(self._force_timeouts),
            'excitation_amplitude': f'{amplitude:g}',
            'excitation_frequency': f'{frequency:g}',
            'failure': self._failure or '',
        }
        self._tick_late_max = 0
        self._diag_interrupted = self._paused or self._failure is not None
        status = DiagnosticStatus(
            level=level, name=f'{self.get_fully_qualified_name()}: simulation',
            message=message, hardware_id=self.get_fully_qualified_name(),
            values=[KeyValue(key=k, value=v) for k, v in values.items()])
        array = DiagnosticArray(status=[status])
        rm.set_stamp(array.header.stamp, self._sim.t)
        self._pub_diag.publish(array)
        self._share('/diagnostics', array)

    # -- sinks and lifetime -------------------------------------------------------

    @property
    def params(self) -> Params:
        """Return the parameters in force (an accepted set takes effect at the next tick)."""
        return self._sim.params

    @property
    def description(self) -> str:
        """Return the URDF published on robot_description."""
        return self._description

    @property
    def counters(self) -> dict[str, int]:
        """
        Return the counts since the start, as /diagnostics reports them.

        ticks: timer callbacks; overruns: timer slots that passed without a tick of their
        own (the tick before ran long, or the process was held up), whose samples the
        next tick published; backlog_ticks: ticks that used up their wall-time budget
        before publishing all that was due; slips: backlogs over MAX_BACKLOG dropped;
        impacts; rejected_commands: refused excitation and external_force messages;
        refused_parameter_sets: sets refused by validation (the excitation topic's too);
        external_force_timeouts: holds ended by the watchdog.
        """
        return {
            'ticks': self._ticks,
            'overruns': self._overruns,
            'backlog_ticks': self._backlog_ticks,
            'slips': self._slips,
            'impacts': self._impacts,
            'rejected_commands': self._rejected_commands,
            'refused_parameter_sets': self._refused_sets,
            'external_force_timeouts': self._force_timeouts,
        }

    @property
    def status(self) -> Status:
        """OK, or FAILED until ``~/reset``."""
        return self._sim.status

    def add_sink(self, sink: Sink) -> None:
        """Send every output and command from now on to ``sink`` as well."""
        self._sinks.append(sink)

    def _drop_sink(self, sink: Sink, exc: Exception) -> None:
        self.get_logger().error(f'{type(sink).__name__} failed and was removed: {exc}')
        self._sinks.remove(sink)

    def _share(self, topic: str, message: Any) -> None:
        for sink in list(self._sinks):
            take = getattr(sink, 'on_published', None)
            if take is not None:
                try:
                    take(topic, message, self._sim.t)
                except Exception as exc:  # noqa: B902 - a broken sink must not stop the rig
                    self._drop_sink(sink, exc)

    def close(self) -> None:
        """Close every sink; safe to call more than once."""
        if self._closed:
            return
        self._closed = True
        for sink in self._sinks:
            try:
                sink.close()
            except Exception as exc:  # noqa: B902 - close the others all the same
                self.get_logger().error(f'{type(sink).__name__} failed to close: {exc}')
        self._sinks.clear()

    def _log_start(self) -> None:
        p = self._sim.params
        rtf = float(p['sim.real_time_factor'])
        self.get_logger().info(
            f'absorber {p.absorber_type}, {self._rate:g} Hz, real-time factor '
            f'{rtf:g}{" (as fast as possible)" if rtf == 0.0 else ""}'
            f'{", paused" if self._paused else ""}')
        if p['record.path']:
            self.get_logger().info(f'recording to {p["record.path"]}')
        if p['rerun.mode'] != 'off':
            self.get_logger().info(f'Rerun view: {p["rerun.mode"]}')


def main(args: Sequence[str] | None = None) -> int:
    """
    Run the node until SIGINT or SIGTERM; return the exit code (0 when stopped).

    A ConfigError (invalid parameters) or RecorderError ends it with one line on stderr
    and the exit code of every program of the package (:func:`pendimpact_ros.cli.common.run_main`).
    """
    return run_main(program_name('sim'), lambda: _run(args))


def _run(args: Sequence[str] | None) -> int:
    check_param_files(sys.argv if args is None else args)
    rclpy.init(args=None if args is None else list(args))
    node: SimNode | None = None
    try:
        node = SimNode(param_files=parameter_files(sys.argv if args is None else args))
        # record.path and rerun.*: before spinning, so that they receive it all from t = 0.
        for sink in open_sinks(node.params, namespace=node.get_namespace(),
                               description=node.description):
            node.add_sink(sink)
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except PendimpactError:
        raise                       # for run_main, even if the context is shut down
    except Exception:
        # rclpy's signal handler shuts the context down at once, possibly in the middle of
        # a tick, whose next publish then fails ("publisher's context is invalid") before
        # Python gets round to raising KeyboardInterrupt. That is the shutdown asked for.
        if rclpy.ok():
            raise
    finally:
        if node is not None:
            node.close()
            node.destroy_node()
        rclpy.try_shutdown()
    return EXIT_OK


if __name__ == '__main__':
    sys.exit(main())

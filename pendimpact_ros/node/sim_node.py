"""
The ``sim`` node: the engine in real time, as a ROS 2 virtual test rig.

Node ``pendimpact_sim`` with the interface of docs/node.md; the process around it (rclpy,
the sinks, the stop) is :mod:`pendimpact_ros.node.process`.

How time goes
    A timing thread of the node's own (:mod:`pendimpact_ros.node.timing`) sleeps to the
    absolute deadline of the next sample and runs the tick; the executor serves the
    callbacks only. A :class:`~pendimpact_ros.node.pacing.Pacer` says which samples
    k / ``sim.publish_rate`` are due (overruns, catching up, slips: there); the tick
    advances the engine to them and publishes every sample and impact, each stamped with
    its own simulated time, which therefore rests on the sample grid between ticks.

Two threads
    The timing thread and the executor share the node's state through one reentrant
    lock (:class:`~pendimpact_ros.node.timing.StateLock`): the tick holds it whole, each
    callback for its whole body (``_locked``), so a callback sees the state between two
    ticks. rclpy's publish is thread-safe; every publisher is used by the tick alone.

The commands and parameters
    Callbacks only check their input and queue it (:mod:`pendimpact_ros.node.commands`);
    the tick applies the queue in arrival order at a step boundary, so all mutation of
    the simulation happens in one place, at the simulated time the sinks receive with
    each command (after the ``~/step`` calls queued before it: a log replays,
    docs/replay.md). Bad input is refused, warned about (throttled) and counted; the
    simulation goes on unchanged. Parameter sets: :mod:`pendimpact_ros.node.parameters`.
    The inputs that change between samples (the excitation's phase switch, the held
    forces) are kept in :mod:`pendimpact_ros.node.inputs`; joint commands are checked
    by :mod:`pendimpact_ros.node.joint_commands`, and with ``sim.lockstep`` each one (or
    a ``~/step``) advances one period in its callback (:mod:`pendimpact_ros.node.lockstep`).

A failure
    A non-finite state stops the simulation with an ERROR diagnostic; the node stays up
    and ``~/reset`` restarts the mechanism from ``initial.state`` (excitation phase 0,
    the inputs kept). Time goes on, so stamps only ever increase.

The sinks
    A recorder, a live view or the Foxglove session plugs in as a
    :class:`~pendimpact_ros.sinks.fanout.Sink` with :meth:`SimNode.add_sink`: it receives
    every core ``Output`` with the parameters in force, and every command.
"""

from __future__ import annotations

import functools
import time
from typing import Any, Callable, Sequence, TypeVar

from geometry_msgs.msg import WrenchStamped
from pendimpact_ros.core.errors import ConfigError, IntegrationError
from pendimpact_ros.core.geometry import joint_names, robot_description
from pendimpact_ros.core.params import NODE_NAME, Params
from pendimpact_ros.core.records import Output
from pendimpact_ros.core.simulator import Simulator, Status
from pendimpact_ros.node import messages as rm
from pendimpact_ros.node import qos
from pendimpact_ros.node.commands import (
    CommandQueue, Excitation, excitation_error, external_force_error, ExternalForce, Pause,
    pause_reply, Reset, reset_reply, SetParams, Step, step_refusal, step_reply, TWO_PI)
from pendimpact_ros.node.diagnostics import CommandCounters, SimulationDiagnostics
from pendimpact_ros.node.inputs import Inputs
from pendimpact_ros.node.joint_commands import (
    check_joint_command, JointCommand, Refusal)
from pendimpact_ros.node.lockstep import Lockstep
from pendimpact_ros.node.pacing import Pacer
from pendimpact_ros.node.parameters import (
    declare_parameters, excitation_parameters, parameter_files, ParameterGate)
from pendimpact_ros.node.publishing import Publishers
from pendimpact_ros.node.refusals import undeclared_refusal
from pendimpact_ros.node.throttle import Throttle
from pendimpact_ros.node.timing import AT_ONCE, StateLock, TimingThread
from pendimpact_ros.sinks.fanout import Sink, SinkFanout
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import InvalidTopicNameException, ParameterNotDeclaredException
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import SetBool, Trigger

#: At most one warning a second per kind of refused input.
WARNING_PERIOD = 1.0
#: ~/step calls queued before a tick beyond which a call is refused (``busy``): the tick
#: applies every queued step at once, so this bounds the time one tick can take.
MAX_QUEUED_STEPS = 100
#: What the start-up line says of lockstep.
LOCKSTEP_NOTE = ', lockstep: each joint command or ~/step advances one period'

_Callback = TypeVar('_Callback', bound=Callable[..., Any])


def _locked(method: _Callback) -> _Callback:
    """Run a callback of the node with its state lock held: between two ticks."""
    @functools.wraps(method)
    def locked(self: SimNode, *args: Any, **kwargs: Any) -> Any:
        with self._lock:
            return method(self, *args, **kwargs)
    return locked  # type: ignore[return-value]


class SimNode(Node):
    """
    The simulator node ``pendimpact_sim``.

    Keyword arguments go to :class:`rclpy.node.Node` (``context``, ``namespace``,
    ``parameter_overrides``, ``cli_args``). Raises ConfigError if the parameters given
    are invalid.
    """

    def __init__(self, *, param_files: Sequence[str] = (), **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        params = declare_parameters(
            self, [*param_files, *parameter_files(kwargs.get('cli_args') or ())])
        self._rate = float(params['sim.publish_rate'])
        # Compile (or load from numba's cache) the engine before the first tick, so that
        # the first ticks are not late.
        Simulator(params, sample_rate=self._rate).advance_to(2.0 / self._rate)
        self._sim = Simulator(params, sample_rate=self._rate)
        self._sinks = SinkFanout(self.get_logger().error)

        self._lock = StateLock()
        self._timing = TimingThread(
            tick=self._tick, next_deadline=self._next_deadline,
            period_ns=lambda: self._pacer.period_ns, lock=self._lock,
            on_error=self._on_timing_error, priority=int(params['sim.realtime_priority']),
            warn=self.get_logger().warning)
        self._timing_error: BaseException | None = None
        self._queue = CommandQueue(on_put=self._timing.wake)
        self._pacer = Pacer(self._rate, float(params['sim.real_time_factor']),
                            paused=bool(params['sim.start_paused']))
        self._fresh_state = True            # the state at the current time is unpublished
        self._inputs = Inputs()             # what pushes the main mass
        self._joints = joint_names(params.absorber_type)
        self._lockstep = Lockstep(bool(params['sim.lockstep']), wall=time.monotonic())
        self._failure: str | None = None

        # Counters for diagnostics.
        self._counts = CommandCounters()
        self._diagnostics = SimulationDiagnostics(self.get_fully_qualified_name(),
                                                  wall=time.monotonic())

        self._warn = Throttle(self.get_logger().warning, WARNING_PERIOD)

        self._out = Publishers(self, params, self._sinks)
        self.create_subscription(Float64MultiArray, 'excitation', self._on_excitation,
                                 qos.COMMANDS)
        self.create_subscription(WrenchStamped, 'external_force', self._on_force,
                                 qos.COMMANDS)
        topic = str(params['joint_commands.topic'])
        try:
            joint_commands = self.create_subscription(
                JointState, topic, self._on_joint_command, qos.JOINT_COMMANDS)
        except InvalidTopicNameException as exc:
            raise ConfigError(f'joint_commands.topic = {topic!r} is invalid: '
                              f'{str(exc).splitlines()[0]}') from None
        services = [self.create_service(Trigger, '~/reset', self._on_reset,
                                        qos_profile=qos.SERVICES),
                    self.create_service(SetBool, '~/pause', self._on_pause,
                                        qos_profile=qos.SERVICES),
                    self.create_service(Trigger, '~/step', self._on_step,
                                        qos_profile=qos.SERVICES)]
        self._out.introspect(services, str(params['services.introspection']))
        # The URDF's <ros2_control> block names the topics as resolved (namespace, remaps).
        self._topics = {'joint_commands': joint_commands.topic_name,
                        'joint_states': self._out.joints.topic_name}
        self._description = robot_description(params, topics=self._topics)
        self._tf = self._out.announce(self._description, params, self._sim.t,
                                      self.get_logger().info)

        self._gate = ParameterGate(self, params, check=self._check_params,
                                   commit=lambda p: self._queue.put(SetParams(p)))

        # The timing thread starts when the executor first spins this node.
        self._start_timer = self.create_timer(
            0.0, self._start_timing, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._log_start()

    # -- callbacks: check and queue -----------------------------------------------

    def set_parameters_atomically(self, parameter_list: list[Parameter]) -> Any:
        """Set ``parameter_list`` as rclpy does, counting a refusal by its kind."""
        gate: ParameterGate | None = getattr(self, '_gate', None)
        if gate is None:        # still declaring
            return super().set_parameters_atomically(parameter_list)
        with self._lock:
            try:
                return gate.counted(parameter_list, lambda: super(
                    SimNode, self).set_parameters_atomically(parameter_list))
            except ParameterNotDeclaredException:
                # Counted; answered with the nearest names (rclpy's service loses them).
                return undeclared_refusal(self, parameter_list)

    def set_parameters(self, parameter_list: list[Parameter]) -> list[Any]:
        """Set each of ``parameter_list`` on its own, as rclpy does, counting refusals."""
        return [self.set_parameters_atomically([parameter]) for parameter in parameter_list]

    def _set_own(self, parameters: list[Parameter]) -> Any:
        # The node's own set (the excitation topic's): a refusal is a refused command.
        return Node.set_parameters_atomically(self, parameters)

    def _effect_time(self) -> float:
        """Return the simulated time [s] a command queued now takes effect at."""
        # The tick applies the queue in order: after the steps queued before it.
        steps = self._queue.count(Step)
        return (self._pacer.k + steps) / self._rate if steps else self._sim.t

    @_locked
    def _on_excitation(self, msg: Float64MultiArray) -> None:
        self._sinks.command('excitation', msg, self._effect_time())
        self._counts.received['excitation'] += 1
        values = list(msg.data)
        error = excitation_error(values, ','.join(d.label for d in msg.layout.dim))
        if error is None and len(values) == 2:
            result = self._set_own(excitation_parameters(values[0], values[1]))
            error = None if result.successful else result.reason
            if error is None:
                self._queue.put(Excitation(values[0], values[1]))
        elif error is None:
            try:
                self._gate.candidate(excitation_parameters(values[0], values[1]))
            except ConfigError as exc:
                error = str(exc)
            else:
                self._queue.put(Excitation(values[0], values[1], values[2] % TWO_PI))
        if error is not None:
            self._reject('excitation', error)

    @_locked
    def _on_force(self, msg: WrenchStamped) -> None:
        now = self._effect_time()
        self._sinks.command('external_force', msg, now)
        self._counts.received['external_force'] += 1
        force = msg.wrench.force.x
        timeout = float(self._gate.accepted['external_force.timeout'])
        stamp = rm.stamp_seconds(msg.header.stamp)
        if stamp == 0.0:
            stamp = now
        error = external_force_error(force, stamp, now=now, timeout=timeout,
                                     period=1.0 / self._rate)
        if error is not None:
            self._reject('external_force', error)
            return
        self._queue.put(ExternalForce(force, stamp))

    @_locked
    def _on_joint_command(self, msg: JointState) -> None:
        self._sinks.command('joint_commands', msg, self._effect_time())
        self._counts.received['joint_commands'] += 1
        checked = check_joint_command(
            msg.name, msg.position, msg.velocity, msg.effort, rm.stamp_seconds(msg.header.stamp),
            joints=self._joints, now=self._sim.t, period=1.0 / self._rate,
            timeout=float(self._gate.accepted['joint_commands.timeout']))
        if isinstance(checked, Refusal):
            self._counts.refused_joint[checked.kind] += 1
            self._reject('joint_commands', f'{checked.kind}: {checked.reason}')
        elif self._lockstep.enabled:
            self._lockstep_step(checked)
        else:
            self._queue.put(checked)

    @_locked
    def _on_reset(self, request: Trigger.Request, response: Trigger.Response
                  ) -> Trigger.Response:
        t = self._effect_time()
        self._sinks.command('~/reset', request, t)
        # Each reset queued starts an episode of its own.
        episode = self._sim.episode + self._queue.count(Reset) + 1
        self._queue.put(Reset(tuple(self._gate.accepted['initial.state'])))
        response.success = True
        response.message = reset_reply(episode, t)
        self._out.served('~/reset', Trigger, request, response, t)
        return response

    @_locked
    def _on_pause(self, request: SetBool.Request, response: SetBool.Response
                  ) -> SetBool.Response:
        t = self._effect_time()
        self._sinks.command('~/pause', request, t)
        pause = bool(request.data)
        self._queue.put(Pause(pause))
        response.success = True
        response.message = pause_reply(pause, t)
        self._out.served('~/pause', SetBool, request, response, t)
        return response

    @_locked
    def _on_step(self, request: Trigger.Request, response: Trigger.Response
                 ) -> Trigger.Response:
        t = self._effect_time()
        self._sinks.command('~/step', request, t)
        steps = self._queue.count(Step)
        failure = None if self._queue.count(Reset) else self._failure   # a reset clears it
        refused = step_refusal(
            paused=self._lockstep.enabled or self._queue.paused_after(self._paused),
            failure=failure, steps=steps, most=MAX_QUEUED_STEPS)
        if self._lockstep.enabled and failure is None:
            # In lockstep a step is the controller's word, paused or not: taken at once.
            self._lockstep_step(None)
            response.success = True
            response.message = step_reply(self._sim.t)
        elif refused is not None:
            response.success = False
            response.message = refused
        else:
            self._queue.put(Step())
            response.success = True
            response.message = step_reply((self._pacer.k + steps + 1) / self._rate)
        self._out.served('~/step', Trigger, request, response, t)
        return response

    def _check_params(self, params: Params) -> None:
        # A set applies after what is queued before it: after a reset, to its state.
        reset = self._queue.last_reset()
        self._sim.check_params(params, state=None if reset is None else reset.state)

    def _reject(self, topic: str, reason: str) -> None:
        self._counts.refused[topic] += 1
        self._warn(topic, f'{topic}: refused: {reason}')

    # -- the tick: apply, advance, publish ----------------------------------------

    def _start_timing(self) -> None:
        self._start_timer.cancel()
        self.destroy_timer(self._start_timer)
        self._timing.start()

    def _next_deadline(self) -> int | None:
        """Return when the next tick is due [ns of CLOCK_MONOTONIC], for the timing thread."""
        pacer = self._pacer
        if not pacer.running:
            return None         # a command wakes the thread
        if pacer.real_time_factor == 0.0:
            return AT_ONCE
        due = pacer.due_ns(pacer.k + 1)
        return AT_ONCE if due is None else due

    def _on_timing_error(self, exc: BaseException) -> None:
        if not self.context.ok():
            # rclpy's signal handler shut the context down, possibly in the middle of a
            # tick, whose next publish then failed: that is the shutdown asked for.
            return
        self._timing_error = exc
        self.get_logger().error(f'the timing thread stopped: {type(exc).__name__}: {exc}')
        # Ends the spin of main(), which raises it.
        self.context.try_shutdown()

    def _tick(self, slot_ns: int, now_ns: int) -> None:
        """
        One tick: apply the queued commands, advance to what is due at ``slot_ns``, publish.

        ``slot_ns`` is the wall time the tick stands for, ``now_ns`` when it began [ns of
        CLOCK_MONOTONIC]. Called with the state lock held, by the timing thread (or by
        any driver of the ticks that holds it).
        """
        pacer = self._pacer
        pacer.start_tick(slot_ns, now_ns)
        self._apply_queue()
        if self._fresh_state and not pacer.halted:
            self._fresh_state = False
            self._run_to(self._sim.t)
        if self._lockstep.enabled:
            self._watch_controller()
        if self._lockstep.drives_time:
            self._publish_clock()
            if self._diagnostics.due(time.monotonic()):
                self._publish_diagnostics()
            return
        behind = pacer.plan()
        if behind is not None:
            self._warn('slip', f'{behind:.3f} s behind real time: dropped the backlog '
                       f'(real-time factor {pacer.real_time_factor:g} is more than this '
                       'machine can hold)')
        while (k := pacer.next_sample(time.monotonic_ns())) is not None:
            self._advance_to_sample(k)
        self._publish_clock()
        if self._diagnostics.due(time.monotonic()):
            self._publish_diagnostics()

    def _advance_to_sample(self, k: int) -> None:
        if self._run_to(k / self._rate):
            self._pacer.reached(k)

    # -- lockstep: the controller's word moves time ----------------------------------

    def _lockstep_step(self, command: JointCommand | None) -> None:
        """Apply what is queued, then ``command``, then advance one period (unless paused)."""
        self._lockstep.heard(time.monotonic())
        self._apply_queue()
        if command is not None:
            self._set_actuator(command)
        if self._failure is not None or (command is not None and self._paused):
            return
        if self._fresh_state:
            self._fresh_state = False
            if not self._run_to(self._sim.t):
                return
        self._lockstep.stepped()
        self._advance_to_sample(self._pacer.k + 1)
        self._publish_clock()

    def _watch_controller(self) -> None:
        p = self._sim.params
        action = self._lockstep.check(time.monotonic(), action=str(p['sim.lockstep_on_timeout']),
                                      timeout=float(p['sim.lockstep_timeout']))
        if action is None:
            return
        warning = self._lockstep.warning(time.monotonic())
        self._warn('lockstep', str(warning))
        if action == 'run' and self._failure is None:
            # The wall clock takes over from the sample reached, as after a reset.
            self._pacer.reset(self._sim.t)
        self._publish_diagnostics()

    def _set_actuator(self, command: JointCommand) -> None:
        self._inputs.actuator.command(command)
        self._apply_forces()

    def _apply_forces(self) -> None:
        self._sim.set_external_force(self._inputs.force)

    def _apply_queue(self) -> None:
        for command in self._queue.take():
            match command:
                case SetParams(params=params):
                    self._apply_params(params)
                case Reset():
                    self._apply_reset()
                case Pause(paused=paused):
                    self._pacer.pause(paused)
                    self._diagnostics.interrupt()
                case Step():
                    k = self._pacer.step()
                    if k is not None:
                        self._advance_to_sample(k)
                case ExternalForce(force=force, stamp=stamp):
                    self._inputs.hold_force(force, stamp)
                    self._apply_forces()
                case JointCommand():
                    self._set_actuator(command)
                case Excitation(phase=phase):
                    self._inputs.switch = command if phase is not None else None

    def _apply_params(self, params: Params) -> None:
        old = self._sim.params
        try:
            self._sim.set_params(params)
        except ConfigError as exc:
            # Checked when the set arrived against the state it would meet; a step queued
            # before it may have moved the absorber since. Put back what is in force.
            self.get_logger().error(f'could not apply the parameters set: {exc}')
            self._gate.put_back(old)
            return
        if params['sim.real_time_factor'] != old['sim.real_time_factor']:
            self._pacer.set_real_time_factor(float(params['sim.real_time_factor']))
            self._diagnostics.interrupt()
        description = robot_description(params, topics=self._topics)
        if description != self._description:
            self._description = description
            self._out.urdf(description)
            self._tf.geometry_changed(params, self._sim.t)

    def _apply_reset(self) -> None:
        self._diagnostics.interrupt()
        self._sim.reset()
        self._failure = None
        self._fresh_state = True
        self._pacer.reset(self._sim.t)

    def _run_to(self, t: float) -> bool:
        """Advance to simulated time ``t``, handling the events on the way; False: failed."""
        while True:
            t_event, kind = self._inputs.next_event(
                self._sim.params, self._sim.t, phase=self._sim.phase,
                omega=self._sim.excitation[1])
            if t_event > t:
                return self._advance(t)
            if not self._advance(t_event):
                return False
            if kind == 'switch':
                self._do_switch()
            else:
                self._inputs.expire(kind, self._sim.t)
                self._apply_forces()

    def _do_switch(self) -> None:
        switch = self._inputs.take_switch()
        result = self._set_own(excitation_parameters(switch.amplitude, switch.frequency))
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
            self._publish(exc.output)
            self._fail(str(exc))
            return False
        self._publish(output)
        return True

    def _fail(self, reason: str) -> None:
        self._failure = reason
        self._pacer.halt(self._sim.t)
        self.get_logger().error(f'simulation stopped: {reason}; call ~/reset to go on')
        self._publish_diagnostics()

    def _publish(self, output: Output) -> None:
        self._out.output(output, self._sim.params, self._sim.episode)

    def _publish_clock(self) -> None:
        self._out.clock(self._sim.t, self._sim.params)

    # -- diagnostics --------------------------------------------------------------

    def _publish_diagnostics(self) -> None:
        wall = time.monotonic()
        inputs = self._inputs.describe(float(self._sim.params['joint_commands.timeout']))
        array = self._diagnostics.build(wall, sim=self._sim, pacer=self._pacer,
                                        failure=self._failure, counters=self.counters,
                                        sinks=self._sinks.statuses(), inputs=inputs,
                                        lockstep=self._lockstep.state,
                                        lockstep_warning=self._lockstep.warning(wall))
        self._out.diagnostics(array, self._sim.t)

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
        """Return the counts since the start, as /diagnostics reports them (CommandCounters)."""
        return self._counts.report(
            self._pacer, impacts=self._out.impacts, parameter_sets=self._gate.refused,
            external_force_timeouts=self._inputs.force_timeouts,
            joint_commands_timeouts=self._inputs.actuator.timeouts, lockstep=self._lockstep)

    @property
    def _paused(self) -> bool:
        # Kept by the pacer, which decides what is due.
        return self._pacer.paused

    @property
    def status(self) -> Status:
        """OK, or FAILED until ``~/reset``."""
        return self._sim.status

    @_locked
    def add_sink(self, sink: Sink) -> None:
        """Send every output and command from now on to ``sink`` as well."""
        self._sinks.add(sink)

    def close(self) -> None:
        """Stop the ticks, then close every sink; safe to call more than once."""
        self._timing.stop()
        self._sinks.close()

    def destroy_node(self) -> None:
        """Stop the ticks and destroy the node as rclpy does."""
        timing: TimingThread | None = getattr(self, '_timing', None)
        if timing is not None:
            timing.stop()
        super().destroy_node()

    @property
    def timing_error(self) -> BaseException | None:
        """Return what stopped the timing thread other than a shutdown, or None."""
        return self._timing_error

    def _log_start(self) -> None:
        p = self._sim.params
        rtf = float(p['sim.real_time_factor'])
        self.get_logger().info(
            f'absorber {p.absorber_type}, {self._rate:g} Hz, real-time factor '
            f'{rtf:g}{" (as fast as possible)" if rtf == 0.0 else ""}'
            f'{", paused" if self._paused else ""}'
            f'{LOCKSTEP_NOTE if self._lockstep.enabled else ""}')
        if p['record.path']:
            from pendimpact_ros.recording.split_log import describe

            self.get_logger().info('recording to ' + describe(
                str(p['record.path']), max_size=int(p['record.max_size']),
                max_duration=float(p['record.max_duration'])))
        if p['rerun.mode'] != 'off':
            self.get_logger().info(f'Rerun view: {p["rerun.mode"]}')

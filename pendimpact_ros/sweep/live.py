"""
``sweep --live``: replay a sweep's parameter sets into a running ``sim`` node.

For each run the node is paused and reset (so that the new stops, if they moved, hold
the absorber), given the run's parameters through its ``set_parameters_atomically``
service, reset again and resumed; its ``joint_states`` and ``impacts`` are then read
for ``duration`` seconds of simulated time, from the time its ``~/reset`` reply gives
(field ``t`` of its JSON message, docs/node.md). The metrics come from those samples and
impacts through :class:`~pendimpact_ros.core.metrics.SeriesExtrema` and
:func:`~pendimpact_ros.core.metrics.compute_metrics`, the code of the offline runs, and go
into the same ``results.csv``. Nodes downstream (and a recorder on the node) see the
whole sequence. The node is left running with the last set (and its own
``sim.real_time_factor``, if ``--live-real-time-factor`` changed it for the sweep).

Only the parameters a running node takes can vary: ``absorber.type`` and ``model.*``
are read-only there, and must equal the node's (start the node with the sweep's base
file). The metrics are those of the samples, at ``sim.publish_rate``: a_max and a_ss
are extrema of samples, the damping loss is integrated from the sampled velocity.
A node that publishes faster than this process can read (a high
``sim.real_time_factor``, or 0: as fast as possible) loses samples, since its writers keep
only the last few; such a run's status says so, and ``--live-real-time-factor`` runs the
node at a pace the sweep can follow for the duration of the sweep.
"""

from __future__ import annotations

import json
import math
import time
from typing import Any, Callable, Iterator, Sequence

import numpy as np
from pendimpact_ros.core import records as R
from pendimpact_ros.core.errors import ConfigError, PendimpactError
from pendimpact_ros.core.metrics import (
    compute_metrics, CONTACT_METRIC_NAMES, METRIC_NAMES, SeriesExtrema,
)
from pendimpact_ros.core.param_specs import NODE_ONLY_PREFIXES, SPEC_BY_NAME, SPECS, STRUCTURAL
from pendimpact_ros.core.params import Params
from pendimpact_ros.sweep.schema import Sweep
from pendimpact_ros.sweep.tasks import OK, Outcome, run_task, Task
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.srv import GetParameters, SetParametersAtomically
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import SetBool, Trigger

#: Parameters a run sets on the node: the physical ones it accepts while running.
SETTABLE = tuple(spec.name for spec in SPECS
                 if not spec.read_only and not spec.name.startswith(NODE_ONLY_PREFIXES))
#: Parameters a run needs the node to have already (it cannot change them).
FIXED = STRUCTURAL

# Fields of the impacts message (core/records.py, docs/node.md): time, normal speed
# before, energy lost, and what a compliant contact adds (NaN for a rigid impact; a
# message of a node from before contacts has only the first eight fields).
_IMPACT_FIELDS = (R.E_T, R.E_VB, R.E_ELOST, R.E_DURATION, R.E_FORCE_MAX,
                  R.E_PENETRATION_MAX)

# The reader keeps everything until the run is taken from it.
_READER = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100_000,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)


def check_sweep(sweep: Sweep) -> None:
    """Refuse a sweep that varies what a running node cannot change."""
    for name in sweep.columns:
        if name in FIXED:
            raise ConfigError(f'{sweep.path}: {name}: read-only on a running node, so --live '
                              'cannot vary it: run one live sweep per value, each against a '
                              'node started with it, or sweep offline')


def _parameter_message(name: str, value: Any) -> ParameterMsg:
    kind = SPEC_BY_NAME[name].kind
    if kind == 'float':
        parameter = Parameter(name, Parameter.Type.DOUBLE, float(value))
    elif kind == 'float[]':
        parameter = Parameter(name, Parameter.Type.DOUBLE_ARRAY, [float(v) for v in value])
    elif kind == 'bool':
        parameter = Parameter(name, Parameter.Type.BOOL, bool(value))
    elif kind == 'int':
        parameter = Parameter(name, Parameter.Type.INTEGER, int(value))
    else:
        parameter = Parameter(name, Parameter.Type.STRING, str(value))
    return parameter.to_parameter_msg()


class LiveBackend:
    """
    Runs tasks on a running ``sim`` node, one after the other.

    Parameters
    ----------
    node
        Fully qualified name of the node, e.g. ``/pendimpact_sim`` or
        ``/rig1/pendimpact_sim``; its topics are in its namespace.
    sweep
        The sweep, to check the node's read-only parameters against it on start.
    timeout
        Wall seconds to wait for the node and its services, and per run beyond
        ``duration / sim.real_time_factor`` [s].
    real_time_factor
        If given, the node's ``sim.real_time_factor`` during the sweep; its own is put
        back at the end. A node running as fast as it can (0) publishes faster than a
        Python reader takes the samples, and runs lose samples.
    domain_id
        ROS domain to join (default: ``ROS_DOMAIN_ID``).

    """

    slots = 1

    def __init__(self, node: str, *, sweep: Sweep, timeout: float = 60.0,
                 real_time_factor: float | None = None,
                 domain_id: int | None = None) -> None:
        if real_time_factor is not None:
            try:
                SPEC_BY_NAME['sim.real_time_factor'].check(real_time_factor)
            except ConfigError as exc:
                raise ConfigError(f'--live-real-time-factor: {exc}') from None
        name = '/' + node.strip('/')
        if name == '/' or '//' in name:
            raise ConfigError(f'--node {node!r}: expected a node name such as '
                              '/pendimpact_sim')
        self.target = name
        self.namespace = name.rsplit('/', 1)[0] or '/'
        self.sweep = sweep
        self.timeout = timeout
        self._domain_id = domain_id
        self._context: Context | None = None
        self._node: Node | None = None
        self._executor: SingleThreadedExecutor | None = None
        self._clients: dict[str, Any] = {}
        self._samples: list[tuple[float, float, float]] = []
        # (t, v_before, energy_lost, duration, force_max, penetration_max) of each impact.
        self._impacts: list[tuple[float, ...]] = []
        self._real_time_factor = 0.0
        self._wanted_factor = real_time_factor
        self._own_factor: float | None = None
        self._rate = 0.0

    # -- connection ---------------------------------------------------------------

    def start(self) -> None:
        """Join the ROS graph, find the node, and check that it can run the sweep."""
        if self._node is not None:
            return
        self._context = Context()
        # SIGINT stays Python's KeyboardInterrupt: the sweep keeps what it did.
        rclpy.init(context=self._context, domain_id=self._domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self._node = Node('pendimpact_sweep_live', namespace=self.namespace,
                          context=self._context)
        self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(self._node)
        services = {
            'set': (SetParametersAtomically, f'{self.target}/set_parameters_atomically'),
            'get': (GetParameters, f'{self.target}/get_parameters'),
            'reset': (Trigger, f'{self.target}/reset'),
            'pause': (SetBool, f'{self.target}/pause'),
        }
        for key, (kind, service) in services.items():
            self._clients[key] = self._node.create_client(kind, service)
        topic = self.namespace.rstrip('/')
        self._node.create_subscription(JointState, f'{topic}/joint_states', self._on_joints,
                                       _READER)
        self._node.create_subscription(Float64MultiArray, f'{topic}/impacts',
                                       self._on_impact, _READER)
        deadline = time.monotonic() + self.timeout
        for key, client in self._clients.items():
            if not self._spin_until(client.service_is_ready, deadline):
                raise ConfigError(f'--live: no node {self.target} answers on '
                                  f'{services[key][1]} within {self.timeout:g} s (is `sim` '
                                  'running, in this ROS_DOMAIN_ID?)')
        values = self._get(('sim.real_time_factor', 'sim.publish_rate', *FIXED), deadline)
        self._real_time_factor = float(values['sim.real_time_factor'])
        self._rate = float(values['sim.publish_rate'])
        if self._wanted_factor is not None:
            self._set_factor(self._wanted_factor, deadline)
            self._own_factor = self._real_time_factor
            self._real_time_factor = self._wanted_factor
        for run in self.sweep.runs:
            for name in FIXED:
                if values[name] != run.params[name]:
                    raise ConfigError(
                        f'{self.sweep.path}: run {run.index} needs {name} = '
                        f'{run.params[name]!r}, but {self.target} has {values[name]!r} '
                        '(read-only on a running node): start it with the base file of '
                        'the sweep')

    def _spin_until(self, done: Callable[[], bool], deadline: float) -> bool:
        assert self._executor is not None
        while not done():
            if time.monotonic() > deadline:
                return False
            self._executor.spin_once(timeout_sec=0.01)
        return True

    def _call(self, key: str, request: Any, deadline: float) -> Any:
        future = self._clients[key].call_async(request)
        if not self._spin_until(future.done, deadline):
            raise PendimpactError(f'--live: {self.target} did not answer a {key} request '
                                  'in time')
        return future.result()

    def _set_factor(self, factor: float, deadline: float) -> None:
        request = SetParametersAtomically.Request(parameters=[
            _parameter_message('sim.real_time_factor', factor)])
        result = self._call('set', request, deadline).result
        if not result.successful:
            raise ConfigError(f'--live-real-time-factor: {self.target} refused '
                              f'sim.real_time_factor = {factor:g}: {result.reason}')

    def _get(self, names: Sequence[str], deadline: float) -> dict[str, Any]:
        response = self._call('get', GetParameters.Request(names=list(names)), deadline)
        return {name: parameter_value_to_python(value)
                for name, value in zip(names, response.values)}

    def _on_joints(self, msg: JointState) -> None:
        stamp = msg.header.stamp
        self._samples.append((stamp.sec + stamp.nanosec * 1e-9, msg.position[0],
                              msg.velocity[0]))

    def _on_impact(self, msg: Float64MultiArray) -> None:
        data = msg.data
        self._impacts.append(tuple(float(data[i]) if i < len(data) else math.nan
                                   for i in _IMPACT_FIELDS))

    # -- runs ---------------------------------------------------------------------

    def run(self, chunks: Iterator[list[Task]]) -> Iterator[list[Outcome]]:
        """
        Run every task on the node, in order.

        The bare-structure runs the plots compare with are offline references, run in
        this process: the node has an absorber (``absorber.type`` is read-only).
        """
        self.start()
        for chunk in chunks:
            for task in chunk:
                yield [self._run(task) if task.table == 'results' else run_task(task)]

    def _run(self, task: Task) -> Outcome:
        try:
            metrics, status = self._measure(task)
        except PendimpactError as exc:
            return Outcome(task.table, task.index, None, ' '.join(str(exc).split()))
        return Outcome(task.table, task.index, metrics, status)

    def _measure(self, task: Task) -> tuple[tuple[float, ...], str]:
        params = Params(task.params)
        deadline = time.monotonic() + self.timeout
        self._call('pause', SetBool.Request(data=True), deadline)
        # The first reset puts the absorber back inside the stops in force, so that new
        # stops hold it too; the set is checked against the state the node has then.
        self._call('reset', Trigger.Request(), deadline)
        # The node checks the set against the state the queued reset puts it in.
        request = SetParametersAtomically.Request(parameters=[
            _parameter_message(name, params[name]) for name in SETTABLE])
        result = self._call('set', request, deadline).result
        if not result.successful:
            raise PendimpactError(f'{self.target} refused the parameters: {result.reason}')
        t0 = self._reset(deadline)
        t_end = t0 + task.duration
        # Samples from before the reset (still in flight) are dropped by their stamps.
        self._samples.clear()
        self._impacts.clear()
        self._call('pause', SetBool.Request(data=False), deadline)
        wall = task.duration / self._real_time_factor if self._real_time_factor > 0 else 0.0
        deadline = time.monotonic() + wall + self.timeout
        half = 0.5 / self._rate
        if not self._spin_until(lambda: bool(self._samples) and self._samples[-1][0] >=
                                t_end - half, deadline):
            reached = self._samples[-1][0] - t0 if self._samples else 0.0
            raise PendimpactError(f'{self.target} stopped publishing {reached:.6g} s into '
                                  f'the run (did the simulation fail? see /diagnostics)')
        return self._metrics(params, t0, t_end, task.steady_periods)

    def _reset(self, deadline: float) -> float:
        """Reset the node; return the simulated time [s] its new episode starts at."""
        reply = self._call('reset', Trigger.Request(), deadline)
        try:
            t0 = json.loads(reply.message)['t'] if reply.success else None
        except (ValueError, TypeError, KeyError):
            t0 = None
        if not isinstance(t0, (int, float)) or isinstance(t0, bool):
            raise PendimpactError(f'{self.target}: ~/reset answered {reply.message!r} '
                                  '(expected a JSON object with the time "t")')
        return float(t0)

    def _metrics(self, params: Params, t0: float, t_end: float,
                 steady_periods: int) -> tuple[tuple[float, ...], str]:
        half = 0.5 / self._rate
        data = np.array([s for s in self._samples if t0 + half < s[0] <= t_end + half])
        impacts = [i for i in self._impacts if t0 < i[0] <= t_end + half]
        if data.size == 0:
            raise PendimpactError(f'{self.target} published no samples in the run')
        t, x, xd = data[:, 0], data[:, 1], data[:, 2]
        # The state at t0 is the initial state (the node publishes it at t0 when t0 is
        # a sample time, and then it may be the old episode's too): take it from the
        # parameters.
        x0, xd0, _, _ = params['initial.state']
        t = np.concatenate(([t0], t))
        x = np.concatenate(([x0], x))
        xd = np.concatenate(([xd0], xd))
        expected = round((t_end - t0) * self._rate)
        lost = expected - (len(t) - 1)
        m1 = float(params['structure.mass'])
        b = float(params['structure.damping'])
        # Damping loss m1 b integral of xd^2 dt, cumulative, by the trapezoidal rule.
        power = m1 * b * xd * xd
        damping = np.concatenate(([0.0], np.cumsum(0.5 * (power[1:] + power[:-1]) *
                                                   np.diff(t))))
        # Impact loss, cumulative at each sample: the impacts up to its time.
        impact_t = np.array([i[0] for i in impacts], dtype=float)
        energy = np.concatenate(([0.0], np.cumsum([i[2] for i in impacts])))
        impact = energy[np.searchsorted(impact_t, t, side='right')]
        period = params.excitation_period
        series = SeriesExtrema(max(t0, t_end - steady_periods * period), t_end, period)
        series.add_samples(t, x, damping, impact)
        series.add_impacts([i[0] for i in impacts], [i[1] for i in impacts])
        # The message does not say which contacts ended at rest on the stop: every
        # duration counts for the shortest, as in a log read back.
        series.add_contacts([i[4] for i in impacts], [i[3] for i in impacts],
                            [i[5] for i in impacts])
        values = tuple(compute_metrics(series.result(), params).to_dict().values())
        if lost > 0:
            return values, (f'incomplete: {lost} of {expected} samples were lost (the node '
                            'publishes faster than the sweep reads: lower '
                            'sim.real_time_factor)')
        # The metrics of compliant contacts are NaN with rigid stops.
        if not all(math.isfinite(v) for name, v in zip(METRIC_NAMES, values)
                   if name not in CONTACT_METRIC_NAMES):
            return values, 'non-finite metrics from the samples'
        return values, OK

    def close(self) -> None:
        """Leave the node running; leave the ROS graph (idempotent)."""
        if self._node is None:
            return
        node, self._node = self._node, None
        try:
            if self._clients.get('pause') is not None and self._context is not None and (
                    self._context.ok()):
                deadline = time.monotonic() + min(self.timeout, 5.0)
                if self._own_factor is not None:
                    self._set_factor(self._own_factor, deadline)
                self._call('pause', SetBool.Request(data=False), deadline)
        except PendimpactError:
            pass
        finally:
            if self._executor is not None:
                self._executor.shutdown()
            node.destroy_node()
            if self._context is not None:
                rclpy.try_shutdown(context=self._context)

"""
The live Foxglove session: a Foxglove WebSocket server in the node (``foxglove.mode: serve``).

The server is the ``foxglove-sdk`` package's (a Rust core with its own threads), bound to
``foxglove.host``:``foxglove.port`` (loopback by default). It plugs into the node as one
more sink (:class:`~pendimpact_ros.sinks.fanout.Sink`) and speaks to the node only through
its ROS interface, as ``ros2 topic pub``, ``ros2 service call`` and ``ros2 param set``
would, so what the app does goes through the same checks, counters and logs:

What the app sees
    The node's topics under their resolved names (the state at most ``foxglove.max_rate``
    samples per simulated second, every k-th sample of the publish grid; impacts and
    diagnostics all), with ``ros2msg`` schemas from rosbags'
    typestore and ``cdr`` payloads, exactly what the MCAP log holds
    (:class:`~pendimpact_ros.recording.recorder.MessageFactory`): joint_states,
    main_mass/accel, impacts, impacts/fields, robot_description, /tf, /tf_static and
    /diagnostics. The app decodes them as it decodes a ROS 2 bridge's, without any
    configuration. Latched topics are sent again whenever a client subscribes. Simulated
    time is broadcast (the server's Time capability) after every batch, so the app's
    clock follows the simulation, frozen while it is paused.

What the app does
    Parameters: read from the node; a set goes to the node's own ``set_parameters``
    service, one parameter at a time as ``ros2 param set`` sends it, so it meets the
    same validation (:class:`~pendimpact_ros.node.parameters.ParameterGate`); a refusal
    comes back to the app as a warning status with the node's reason, and the values in
    force. Services: ``~/reset``, ``~/pause``, ``~/step`` are advertised with the
    std_srvs schemas and forwarded to the node's services. Client publish: messages the
    app publishes on ``excitation`` or ``external_force`` (cdr or json) are published on
    the node's topics.

Never stalling the tick
    The tick only appends its output to a bounded deque (:data:`QUEUE_OUTPUTS`; when
    full the oldest goes, counted). A sender thread takes the deque every
    :data:`SEND_INTERVAL`, encodes in bulk only what a client subscribes to, and logs
    it; the SDK queues each client's messages (:data:`CLIENT_BACKLOG`) and drops a slow
    client's oldest. The app's requests run on the SDK's threads and on a small helper
    node (``pendimpact_sim_foxglove``) spun in a thread of its own: nothing here runs
    on, or locks, the thread that ticks. Every entry point is safe to call from any
    thread.

How it keeps up is one more status in /diagnostics (``NODE: foxglove server``).
"""

from __future__ import annotations

import collections
import dataclasses
import json
import math
import threading
import time
from typing import Any, Callable

import numpy as np

from pendimpact_ros.core import records as R
from pendimpact_ros.core.param_specs import SPEC_BY_NAME, SPECS
from pendimpact_ros.core.params import Params
from pendimpact_ros.core.records import ImpactEvents, Output, to_nanoseconds
from pendimpact_ros.core.topics import resolve, TOPICS
from pendimpact_ros.node import qos
from pendimpact_ros.node.foxglove_values import (
    command_type, fill_message, foxglove_value, parameter_value, ros2msg_text, std_srv)
from pendimpact_ros.sinks.worker import SinkStatus
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.srv import SetParameters
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.serialization import deserialize_message, serialize_message

#: Outputs the tick may leave for the sender before the oldest is dropped: 2 s at 1 kHz.
QUEUE_OUTPUTS = 2000
#: How often the sender takes what the tick left [s]: 50 batches a second.
SEND_INTERVAL = 0.02
#: Messages the SDK queues per client before it drops that client's oldest.
CLIENT_BACKLOG = 4096
#: How long an app's request waits for the node's reply [s].
REPLY_TIMEOUT = 5.0
#: The state topics, sent every sample, in the order they are encoded.
STATE_TOPICS = ('joint_states', 'main_mass/accel', '/tf')
#: Topics sent once and again to every new subscriber.
LATCHED_TOPICS = ('robot_description', 'impacts/fields', '/tf_static')
#: The node's topics the app may publish on, as a ROS publisher would.
COMMAND_TOPICS = ('excitation', 'external_force')
#: The node's services the app may call: name -> std_srvs type.
SERVICES = {'reset': 'Trigger', 'pause': 'SetBool', 'step': 'Trigger'}


@dataclasses.dataclass(frozen=True)
class SessionStatus(SinkStatus):
    """How the server keeps up, with what the app asked of the node (for /diagnostics)."""

    subscriptions: int = 0
    app_messages: int = 0
    refused_app_messages: int = 0
    parameter_sets: int = 0
    refused_parameter_sets: int = 0
    service_calls: int = 0

    def values(self) -> dict[str, str]:
        """Return the fields as the key-value strings of a diagnostic status."""
        return {**super().values(), 'subscriptions': str(self.subscriptions),
                'app_messages': str(self.app_messages),
                'refused_app_messages': str(self.refused_app_messages),
                'app_parameter_sets': str(self.parameter_sets),
                'refused_app_parameter_sets': str(self.refused_parameter_sets),
                'app_service_calls': str(self.service_calls)}


def state_decimation(publish_rate: float, max_rate: float) -> int:
    """
    Return k: the app gets every k-th sample, at most ``max_rate`` [Hz] (0: every one).

    Rates are of simulated time; k = ceil(publish_rate / max_rate), at least 1.
    """
    if max_rate <= 0.0:
        return 1
    return max(1, math.ceil(publish_rate / max_rate - 1e-9))


class FoxgloveSession:
    """
    The Foxglove WebSocket server of one node: a sink of the node, and the app's way in.

    Parameters
    ----------
    node
        The simulator node (its context, name, namespace and parameters are used; its
        state is not touched).
    params
        The parameters the run starts with (``foxglove.*``, the mechanism).
    description
        The URDF the node publishes on robot_description.
    start_time
        Simulated time [s] the run starts at.

    Raises
    ------
    ConfigError
        If the SDK is not installed (a MissingExtraError, checked before: the caller
        uses :func:`pendimpact_ros.cli.extras.require`).
    RuntimeError
        If the server cannot bind its address (a port in use).

    """

    def __init__(self, node: Node, params: Params, *, description: str,
                 start_time: float = 0.0) -> None:
        import foxglove
        from foxglove.websocket import Capability
        from pendimpact_ros.recording import typestore
        from pendimpact_ros.recording.recorder import MessageFactory

        # The SDK's own warnings (a client dropped, a bad frame) go to Python's logging,
        # which prints them on stderr, the node's log (FOXGLOVE_LOG_LEVEL overrides).
        foxglove.set_log_level('WARNING')
        self._foxglove = foxglove
        self._node = node
        self._namespace = node.get_namespace()
        self._factory = MessageFactory(params, description)
        self._params = params
        self._rate = float(params['sim.publish_rate'])
        self._every = state_decimation(self._rate, float(params['foxglove.max_rate']))
        self._lock = threading.Lock()
        self._pending: collections.deque[tuple[Any, ...]] = collections.deque()
        self._dropped = 0
        self._oldest_wall: float | None = None
        self._latched_due = True
        self._counts: collections.Counter[str] = collections.Counter()
        self._closed = False
        self._t_ns = to_nanoseconds(start_time)

        self._context = foxglove.Context()
        self._channels: dict[str, Any] = {}
        for name in (*STATE_TOPICS, 'impacts', *LATCHED_TOPICS, '/diagnostics'):
            definition = typestore.definition(TOPICS[name].typename)
            schema = foxglove.Schema(name=definition.name, encoding=definition.encoding,
                                     data=definition.text.encode())
            self._channels[name] = foxglove.Channel(
                resolve(name, self._namespace), schema=schema, message_encoding='cdr',
                context=self._context, metadata={'topic_type_hash': definition.type_hash})

        # The helper node: clients of the node's services, publishers on its command topics.
        self._helper = Node(f'{node.get_name()}_foxglove', namespace=self._namespace,
                            context=node.context, start_parameter_services=False)
        self._executor = SingleThreadedExecutor(context=node.context)
        self._executor.add_node(self._helper)
        fqn = node.get_fully_qualified_name()
        self._param_client = self._helper.create_client(SetParameters, f'{fqn}/set_parameters')
        self._service_clients: dict[str, Any] = {}
        self._service_types: dict[str, Any] = {}
        services = []
        for name, kind in SERVICES.items():
            srv = std_srv(kind)
            full = f'{fqn}/{name}'
            self._service_types[full] = srv
            self._service_clients[full] = self._helper.create_client(srv, full)
            services.append(self._service(full, kind, srv))
        self._publishers = {
            name: (self._helper.create_publisher(command_type(name), name, qos.COMMANDS),
                   command_type(name)) for name in COMMAND_TOPICS}
        self._advertised: dict[tuple[int, int], tuple[str, str]] = {}
        self._spinner = threading.Thread(target=self._spin, name='foxglove-ros', daemon=True)
        self._spinner.start()

        try:
            self._server = foxglove.start_server(
                name=fqn, host=str(params['foxglove.host']), port=int(params['foxglove.port']),
                capabilities=[Capability.Parameters, Capability.Services,
                              Capability.ClientPublish, Capability.Time],
                supported_encodings=['cdr', 'json'], server_listener=_Listener(self),
                services=services, context=self._context, message_backlog_size=CLIENT_BACKLOG)
        except BaseException:
            self._stop_helper()
            raise
        self._wake = threading.Event()
        self._sender = threading.Thread(target=self._send_loop, name='foxglove-send',
                                        daemon=True)
        self._sender.start()

    # -- the sink: the tick's side (never blocks) ----------------------------------

    @property
    def port(self) -> int:
        """Return the port the server listens on."""
        return int(self._server.port)

    @property
    def url(self) -> str:
        """Return the address a Foxglove app opens (``ws://HOST:PORT``)."""
        return f'ws://{self._params["foxglove.host"]}:{self.port}'

    def on_output(self, output: Output, params: Params, episode: int) -> None:
        """Leave one core output for the sender."""
        self._put(('output', output.samples.data, output.impacts.data, params))

    def on_command(self, topic: str, message: Any, sim_time: float) -> None:
        """Commands are not sent to the app (it sees their effect)."""

    def on_published(self, topic: str, message: Any, sim_time: float) -> None:
        """Leave /diagnostics for the sender, copied out of the rclpy message."""
        if topic == '/diagnostics':
            self._put(('message', topic, serialize_message(message), to_nanoseconds(sim_time)))

    def _put(self, item: tuple[Any, ...]) -> None:
        with self._lock:
            if len(self._pending) >= QUEUE_OUTPUTS:
                self._pending.popleft()
                self._dropped += 1
            if not self._pending:
                self._oldest_wall = time.monotonic()
            self._pending.append(item)

    def _count(self, key: str, n: int = 1) -> None:
        # The SDK calls in from several threads.
        with self._lock:
            self._counts[key] += n

    def status(self) -> SessionStatus:
        """Return how the server keeps up and what the app asked, for /diagnostics."""
        with self._lock:
            queued = len(self._pending)
            oldest = self._oldest_wall
            dropped = self._dropped
            c = dict(self._counts)
        return SessionStatus(
            name='foxglove server', alive=not self._closed, queued_batches=queued,
            dropped_batches=dropped,
            behind=0.0 if oldest is None or not queued else time.monotonic() - oldest,
            subscriptions=c.get('subscriptions', 0), app_messages=c.get('app_messages', 0),
            refused_app_messages=c.get('refused_app_messages', 0),
            parameter_sets=c.get('parameter_sets', 0),
            refused_parameter_sets=c.get('refused_parameter_sets', 0),
            service_calls=c.get('service_calls', 0))

    def close(self) -> None:
        """Stop the server, the sender and the helper node; again does nothing."""
        if self._closed:
            return
        self._closed = True
        self._wake.set()
        self._sender.join(timeout=2.0)
        self._server.stop()
        self._stop_helper()

    def _stop_helper(self) -> None:
        self._executor.shutdown(timeout_sec=1.0)
        self._spinner.join(timeout=2.0)
        self._helper.destroy_node()

    # -- the sender thread ---------------------------------------------------------

    def _send_loop(self) -> None:
        while not self._closed:
            self._wake.wait(SEND_INTERVAL)
            self._wake.clear()
            try:
                self._send_pending()
            except Exception as exc:  # noqa: B902 - the session must not take the rig down
                self._node.get_logger().error(f'foxglove server: could not send: {exc}')

    def _send_pending(self) -> None:
        with self._lock:
            items = list(self._pending)
            self._pending.clear()
            self._oldest_wall = None
        if self._latched_due:
            self._latched_due = False
            self._send_latched()
        samples, impacts = [], []
        for item in items:
            if item[0] == 'output':
                _, rows, events, params = item
                if params is not self._params:
                    self._parameters_changed(params)
                samples.append(rows)
                impacts.append(events)
            else:
                _, topic, payload, t_ns = item
                self._channels[topic].log(payload, log_time=t_ns)
        if samples:
            self._send_state(np.concatenate(samples), np.concatenate(impacts))
        self._server.broadcast_time(self._t_ns)

    def _send_state(self, samples: Any, impacts: Any) -> None:
        if self._every > 1 and len(samples):
            # Every k-th sample of the publish grid, the same ones whatever the batches.
            index = np.rint(samples[:, R.S_T] * self._rate).astype(np.int64)
            samples = samples[index % self._every == 0]
        if len(samples):
            t_ns = R.to_nanoseconds_array(samples[:, R.S_T])
            self._t_ns = int(t_ns[-1])
            encoder, tf = self._factory.state_encoder, self._factory.tf
            encoders: dict[str, Callable[[], list[bytes]]] = {
                'joint_states': lambda: encoder.joint_states.encode(columns, t_ns),
                'main_mass/accel': lambda: encoder.accel.encode(columns, t_ns),
                '/tf': lambda: tf.encode(samples, t_ns),
            }
            columns = {name: samples[:, int(name)]
                       for name in (*encoder.joint_states.names, *encoder.accel.names)}
            for name in STATE_TOPICS:
                channel = self._channels[name]
                if channel.has_sinks():
                    for stamp, payload in zip(t_ns.tolist(), encoders[name]()):
                        channel.log(payload, log_time=stamp)
        channel = self._channels['impacts']
        if len(impacts) and channel.has_sinks():
            for event in ImpactEvents(impacts):
                channel.log(self._factory.impact(event), log_time=to_nanoseconds(event.t))

    def _send_latched(self) -> None:
        factory = self._factory
        payloads = {'robot_description': factory.description(),
                    'impacts/fields': factory.impact_fields(),
                    '/tf_static': factory.tf.static_message(self._t_ns)}
        for name, payload in payloads.items():
            if payload is not None:
                self._channels[name].log(payload, log_time=self._t_ns)

    def _parameters_changed(self, params: Params) -> None:
        old, self._params = self._params, params
        changed = [s.name for s in SPECS if params[s.name] != old[s.name]]
        if changed:
            self._server.publish_parameter_values(
                [self._parameter(name, params[name]) for name in changed])
        if self._factory.robot_description != self._node_description():
            self._factory = type(self._factory)(params, self._node_description())
            self._latched_due = True

    def _node_description(self) -> str:
        return str(getattr(self._node, 'description', self._factory.robot_description))

    # -- the app's side: SDK threads -------------------------------------------------

    def subscribed(self, topic: str, added: bool) -> None:
        """Count a subscription; a latched topic is sent again to a new subscriber."""
        self._count('subscriptions', 1 if added else -1)
        if added and any(topic == resolve(name, self._namespace) for name in LATCHED_TOPICS):
            self._latched_due = True
            self._wake.set()

    def get_parameters(self, names: list[str]) -> list[Any]:
        """Return the node's parameters named (all of ours when none are)."""
        wanted = names or [spec.name for spec in SPECS]
        found = []
        for name in wanted:
            if self._node.has_parameter(name):
                found.append(self._parameter(name, self._node.get_parameter(name).value))
        return found

    def set_parameters(self, parameters: list[Any]) -> list[Any]:
        """Set each through the node's set_parameters service; return the values in force."""
        for parameter in parameters:
            self._count('parameter_sets')
            reason = self._set_one(parameter)
            if reason is not None:
                self._count('refused_parameter_sets')
                self._server.publish_status(f'{parameter.name}: refused: {reason}',
                                            self._foxglove.StatusLevel.Warning)
        return self.get_parameters([p.name for p in parameters])

    def _set_one(self, parameter: Any) -> str | None:
        hint = parameter.type == self._foxglove.ParameterType.Float64 or (
            parameter.type == self._foxglove.ParameterType.Float64Array)
        try:
            value = parameter_value(parameter.get_value(), float_hint=hint)
        except ValueError as exc:
            return str(exc)
        request = SetParameters.Request(
            parameters=[ParameterMsg(name=parameter.name, value=value)])
        response = self._call(self._param_client, request)
        if isinstance(response, str):
            return response
        (result,) = response.results
        return None if result.successful else str(result.reason)

    def _parameter(self, name: str, value: Any) -> Any:
        spec = SPEC_BY_NAME.get(name)
        kind = None
        if spec is not None and spec.kind == 'float':
            kind = self._foxglove.ParameterType.Float64
            value = float(value)
        elif spec is not None and spec.kind == 'float[]':
            kind = self._foxglove.ParameterType.Float64Array
            value = [float(v) for v in value]
        return self._foxglove.Parameter(name, value=foxglove_value(value), type=kind)

    def _service(self, name: str, kind: str, srv: Any) -> Any:
        fg = self._foxglove

        def message_schema(part: str, message_type: Any) -> Any:
            return fg.MessageSchema(encoding='cdr', schema=fg.Schema(
                name=f'std_srvs/srv/{kind}_{part}', encoding='ros2msg',
                data=ros2msg_text(message_type).encode()))

        schema = fg.ServiceSchema(f'std_srvs/srv/{kind}',
                                  request=message_schema('Request', srv.Request),
                                  response=message_schema('Response', srv.Response))
        return fg.Service(name, schema=schema, handler=self._call_service)

    def _call_service(self, request: Any) -> bytes:
        # A raised exception goes back to the app as the call's failure, with its text.
        self._count('service_calls')
        srv = self._service_types[request.service_name]
        if request.encoding != 'cdr':
            raise ValueError(f'{request.service_name} takes cdr requests, not '
                             f'{request.encoding!r}')
        message = srv.Request()
        if srv.Request.get_fields_and_field_types().keys() - {
                'structure_needs_at_least_one_member'}:
            try:
                message = deserialize_message(bytes(request.payload), srv.Request)
            except Exception as exc:  # noqa: B902 - rclpy raises bare errors on bad bytes
                raise ValueError(f'{request.service_name}: the request does not decode as '
                                 f'{srv.__name__}: {exc}') from None
        response = self._call(self._service_clients[request.service_name], message)
        if isinstance(response, str):
            raise RuntimeError(f'{request.service_name}: {response}')
        return bytes(serialize_message(response))

    def _call(self, client: Any, request: Any) -> Any:
        """Return the node's reply to ``request``, or why there is none (a str)."""
        if not client.wait_for_service(timeout_sec=REPLY_TIMEOUT):
            return f'the node does not offer {client.srv_name}'
        done = threading.Event()
        future = client.call_async(request)
        future.add_done_callback(lambda _: done.set())
        if not done.wait(REPLY_TIMEOUT):
            client.remove_pending_request(future)
            return f'no reply from {client.srv_name} within {REPLY_TIMEOUT:g} s'
        return future.result()

    def client_advertised(self, client_id: int, channel: Any) -> None:
        """Note a channel the app advertises, to publish on (ClientPublish)."""
        self._advertised[(client_id, channel.id)] = (channel.topic, channel.encoding)

    def client_unadvertised(self, client_id: int, channel_id: int) -> None:
        """Forget a channel the app advertised."""
        self._advertised.pop((client_id, channel_id), None)

    def client_message(self, client_id: int, channel_id: int, data: bytes) -> None:
        """Publish a message the app sent on the node's command topic."""
        self._count('app_messages')
        topic, encoding = self._advertised.get((client_id, channel_id), ('', ''))
        error = self._publish_command(topic, encoding, data)
        if error is not None:
            self._count('refused_app_messages')
            self._server.publish_status(f'{topic or "a message"}: refused: {error}',
                                        self._foxglove.StatusLevel.Warning)

    def _publish_command(self, topic: str, encoding: str, data: bytes) -> str | None:
        name = next((n for n in COMMAND_TOPICS
                     if topic in (n, resolve(n, self._namespace))), None)
        if name is None:
            return (f'the app may publish on {", ".join(COMMAND_TOPICS)} only, not '
                    f'{topic!r}' if topic else 'on a channel it did not advertise')
        publisher, message_type = self._publishers[name]
        try:
            if encoding == 'cdr':
                message = deserialize_message(bytes(data), message_type)
            elif encoding == 'json':
                message = fill_message(message_type(), json.loads(bytes(data)))
            else:
                return f'encoding {encoding!r}: the server takes cdr or json'
        except ValueError as exc:
            return str(exc)
        except Exception as exc:  # noqa: B902 - rclpy raises bare errors on bad bytes
            return f'the message does not decode as {message_type.__name__}: {exc}'
        publisher.publish(message)
        return None

    def _spin(self) -> None:
        try:
            self._executor.spin()
        except ExternalShutdownException:
            pass


class _Listener:
    """The SDK's server listener: hands each event to the session."""

    def __init__(self, session: FoxgloveSession) -> None:
        self._session = session

    def on_subscribe(self, client: Any, channel: Any) -> None:
        self._session.subscribed(channel.topic, True)

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        self._session.subscribed(channel.topic, False)

    def on_client_advertise(self, client: Any, channel: Any) -> None:
        self._session.client_advertised(client.id, channel)

    def on_client_unadvertise(self, client: Any, client_channel_id: int) -> None:
        self._session.client_unadvertised(client.id, client_channel_id)

    def on_message_data(self, client: Any, client_channel_id: int, data: bytes) -> None:
        self._session.client_message(client.id, client_channel_id, data)

    def on_get_parameters(self, client: Any, param_names: list[str],
                          request_id: str | None = None) -> list[Any]:
        return self._session.get_parameters(param_names)

    def on_set_parameters(self, client: Any, parameters: list[Any],
                          request_id: str | None = None) -> list[Any]:
        return self._session.set_parameters(parameters)

    def on_parameters_subscribe(self, param_names: list[str]) -> None:
        pass

    def on_parameters_unsubscribe(self, param_names: list[str]) -> None:
        pass

    def on_connection_graph_subscribe(self) -> None:
        pass

    def on_connection_graph_unsubscribe(self) -> None:
        pass

    def on_playback_control_request(self, playback_control_request: Any) -> None:
        return None


def open_session(node: Any) -> FoxgloveSession | None:
    """
    Open the session ``foxglove.mode`` asks for (None when off), logging its address.

    Raises
    ------
    MissingExtraError
        If ``foxglove.mode`` is serve and the SDK is not installed.
    ConfigError
        If the server cannot listen on ``foxglove.host``:``foxglove.port``.

    """
    from pendimpact_ros.cli.extras import require
    from pendimpact_ros.core.errors import ConfigError

    params = node.params
    if params['foxglove.mode'] == 'off':
        return None
    require('foxglove.mode serve', 'foxglove')
    try:
        session = FoxgloveSession(node, params, description=node.description)
    except RuntimeError as exc:
        raise ConfigError(f'foxglove.mode serve: cannot listen on {params["foxglove.host"]}:'
                          f'{params["foxglove.port"]}: {exc}') from None
    node.get_logger().info(f'Foxglove server on {session.url} (open it in the Foxglove app)')
    return session

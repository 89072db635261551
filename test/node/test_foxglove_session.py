"""
The live Foxglove session of the installed ``sim``, driven as the Foxglove app drives it.

One node process (config/paper_single.yaml, ``foxglove.mode: serve`` on a free port of
the loopback) serves the tests of this module in order. The client speaks Foxglove's
WebSocket protocol itself (:mod:`helpers.foxglove_client`, on the ``websockets``
package), never through the SDK; messages are decoded with rosbags' CDR reader from the
schema the server advertised. What the node did is checked over ROS as well, by an
observer in a private rclpy Context: the app's parameter set is what ``ros2 param get``
then says, the app's reset starts an episode the node's diagnostics count. The node also
records an MCAP log; the last test stops it (SIGINT, the server on, a client connected)
and checks that the log opens in Foxglove as it is: the encodings Foxglove's ROS 2
support reads (the MCAP registry's ``ros2`` profile: ``ros2msg`` schemas, ``cdr``
messages, the QoS of each channel), and the same schemas the live session advertised.
"""

from __future__ import annotations

import collections
import json
import os
from pathlib import Path
import re
import signal
import time
from typing import Any, Iterator

from helpers.foxglove_client import (
    cdr_bool, cdr_empty, decode_bool_string, FoxgloveClient)
from helpers.installed import installed
from helpers.node_process import NODE, Observer, start_sim
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from pendimpact_ros.node.foxglove import state_decimation
import pytest
from rosbags.typesys import get_typestore, Stores
from rosbags.typesys.msg import get_types_from_msg

NAMESPACE = f'/test_foxglove_{os.getpid()}'
PERIOD_NS = 10_000_000             # sim.publish_rate 100 Hz of paper_single.yaml
ADDRESS = re.compile(r'Foxglove server on (ws://[\d.]+:\d+)')
# Every channel docs/foxglove.md names, with the ROS type a Foxglove user's panels expect.
CHANNELS = {
    f'{NAMESPACE}/joint_states': 'sensor_msgs/msg/JointState',
    f'{NAMESPACE}/main_mass/accel': 'sensor_msgs/msg/Imu',
    f'{NAMESPACE}/impacts': 'std_msgs/msg/Float64MultiArray',
    f'{NAMESPACE}/impacts/fields': 'std_msgs/msg/String',
    f'{NAMESPACE}/robot_description': 'std_msgs/msg/String',
    '/tf': 'tf2_msgs/msg/TFMessage',
    '/tf_static': 'tf2_msgs/msg/TFMessage',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
}
SERVICES = {f'{NAMESPACE}/{NODE}/reset': 'std_srvs/srv/Trigger',
            f'{NAMESPACE}/{NODE}/pause': 'std_srvs/srv/SetBool',
            f'{NAMESPACE}/{NODE}/step': 'std_srvs/srv/Trigger'}


class Session:
    """The sim process, its Foxglove address, a protocol client and a ROS observer."""

    def __init__(self, log: Path) -> None:
        self.log = log
        self.mcap = log.with_name('run.mcap')
        self.process = start_sim(log, NAMESPACE, '-p', 'foxglove.mode:=serve',
                                 '-p', 'foxglove.port:=0', '-p', f'record.path:={self.mcap}')
        deadline = time.monotonic() + 120.0      # a first start compiles the engine
        while not (found := ADDRESS.search(self.output())):
            assert self.process.poll() is None and time.monotonic() < deadline, self.output()
            time.sleep(0.1)
        self.client = FoxgloveClient(found[1])
        self.observer = Observer(NAMESPACE)
        self.store = get_typestore(Stores.EMPTY)

    def output(self) -> str:
        return self.log.read_text(errors='replace')

    def decode(self, topic: str, payload: bytes) -> Any:
        """Decode with rosbags, from the schema text the server advertised."""
        channel = self.client.channels[topic]
        name = channel['schemaName']
        if name not in self.store.types:
            self.store.register(_types_of(name, channel['schema']))
        return self.store.deserialize_cdr(payload, name)

    def received(self, subscription: int, topic: str) -> list[tuple[int, Any]]:
        return [(t, self.decode(topic, p)) for t, p in self.client.messages[subscription]]

    def diagnostic(self, name: str, subscription: int, after: int = 0) -> dict[str, str]:
        """Return the values of status ``NODE: name`` of the newest /diagnostics after."""
        def found() -> list[Any]:
            return [s for _, m in self.received(subscription, '/diagnostics')[after:]
                    for s in m.status if s.name == f'{NAMESPACE}/{NODE}: {name}']
        self.client.pump_until(lambda: bool(found()), timeout=5.0)
        return {v.key: v.value for v in found()[-1].values}


def _types_of(name: str, text: str) -> dict[str, Any]:
    # ros2msg schema data: the type's definition, then each dependency after a line of
    # '=' and 'MSG: pkg/Type' (the MCAP registry's ros2msg format).
    sections = re.split(r'^=+\n', text, flags=re.MULTILINE)
    types = dict(get_types_from_msg(sections[0], name))
    for section in sections[1:]:
        header, _, body = section.partition('\n')
        dep = header.removeprefix('MSG: ').strip()
        pkg, _, typ = dep.partition('/')
        types.update(get_types_from_msg(body, f'{pkg}/msg/{typ}'))
    return types


@pytest.fixture(scope='module')
def session(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Session]:
    log = tmp_path_factory.mktemp('foxglove') / 'sim.log'
    made: Session | None = None
    try:
        made = Session(log)
        yield made
    finally:
        if made is not None:
            made.client.close()
            made.observer.close()
            process = made.process
        else:
            process = None
        if process is not None and process.poll() is None:
            process.kill()
            process.wait()


@pytest.mark.parametrize('publish_rate, max_rate, every', [
    (100.0, 100.0, 1), (1000.0, 100.0, 10), (100.0, 30.0, 4), (1000.0, 300.0, 4),
    (100.0, 0.0, 1), (100.0, 1000.0, 1)])
def test_the_app_gets_at_most_max_rate_samples_a_second(
        publish_rate: float, max_rate: float, every: int) -> None:
    assert state_decimation(publish_rate, max_rate) == every
    if max_rate:       # the smallest k that keeps under max_rate
        assert publish_rate / every <= max_rate
        assert every == 1 or publish_rate / (every - 1) > max_rate


def test_the_server_says_what_it_offers(session: Session) -> None:
    client = session.client
    client.pump_until(lambda: set(CHANNELS) <= set(client.channels)
                      and set(SERVICES) <= set(client.services))
    assert client.ws.subprotocol in ('foxglove.sdk.v1', 'foxglove.websocket.v1')
    assert client.server_info is not None
    assert {'parameters', 'services', 'clientPublish', 'time'} <= set(
        client.server_info['capabilities'])
    for topic, typename in CHANNELS.items():
        channel = client.channels[topic]
        # What the Foxglove app decodes without configuration: ROS 2 messages.
        assert (channel['schemaName'], channel['schemaEncoding'], channel['encoding']) == (
            typename, 'ros2msg', 'cdr'), topic
    for name, typename in SERVICES.items():
        service = client.services[name]
        assert service['type'] == typename
        assert service['request']['encoding'] == 'cdr'
        assert service['request']['schemaEncoding'] == 'ros2msg'


def _panels_refer_to(layout: dict[str, Any]) -> tuple[set[str], set[str], set[str]]:
    """Return the topics, published topics and services the layout's panels name."""
    topics, published, services = set(), set(), set()
    for panel, config in layout['configById'].items():
        kind = panel.partition('!')[0]
        if kind == 'Plot':
            topics |= {re.match(r'(/[\w/]+?)\.', p['value'])[1] for p in config['paths']}
        elif kind == 'RawMessages':
            topics.add(config['topicPath'])
        elif kind == 'DiagnosticSummary':
            topics.add(config['topicToRender'])
        elif kind == '3D':
            topics |= set(config['topics'])
            topics |= {layer['topic'] for layer in config['layers'].values() if 'topic' in layer}
        elif kind == 'Publish':
            published.add(config['topicName'])
        elif kind == 'CallService':
            services.add(config['serviceName'])
    return topics, published, services


def test_the_shipped_layout_names_what_the_server_offers(session: Session) -> None:
    # config/foxglove/pendimpact_sim.json as installed, for a node in the root namespace:
    # here the node runs in NAMESPACE, so its relative names are moved there.
    path = installed('share', 'pendimpact_ros', 'config', 'foxglove', 'pendimpact_sim.json')
    layout = json.loads(path.read_text())

    def leaves(node: Any) -> set[str]:
        return {node} if isinstance(node, str) else leaves(node['first']) | leaves(
            node['second'])

    assert leaves(layout['layout']) == set(layout['configById'])
    topics, published, services = _panels_refer_to(layout)
    assert topics and published and services

    def here(name: str) -> str:
        return name if name in ('/tf', '/tf_static', '/diagnostics') else NAMESPACE + name

    client = session.client
    client.pump_until(lambda: set(SERVICES) <= set(client.services))
    assert {here(t) for t in topics} <= set(client.channels)
    assert {here(s) for s in services} <= set(client.services)
    assert {t.rpartition('/')[2] for t in published} <= {'excitation', 'external_force'}


def test_a_subscriber_receives_and_decodes_joint_states(session: Session) -> None:
    client = session.client
    topic = f'{NAMESPACE}/joint_states'
    sub = client.subscribe(topic)
    client.pump_until(lambda: len(client.messages[sub]) >= 30)
    received = session.received(sub, topic)
    stamps = []
    for log_time, message in received:
        assert list(message.name) == ['main_mass_joint', 'pendulum_joint']
        assert len(message.position) == len(message.velocity) == len(message.effort) == 2
        stamp = message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec
        assert log_time == stamp          # logged at its simulated time
        stamps.append(stamp)
    # Every sample, in order, on the publish grid (the server drops none at this rate).
    assert all(b - a == PERIOD_NS for a, b in zip(stamps, stamps[1:])), stamps
    # The server's time follows simulated time.
    client.pump_until(lambda: bool(client.times) and client.times[-1] >= stamps[-1])
    assert client.times == sorted(client.times)


def test_the_urdf_and_its_transforms_are_there(session: Session) -> None:
    client = session.client
    description = f'{NAMESPACE}/robot_description'
    sub_urdf = client.subscribe(description)
    sub_tf = client.subscribe('/tf')
    sub_static = client.subscribe('/tf_static')
    client.pump_until(lambda: bool(client.messages[sub_urdf]) and len(
        client.messages[sub_tf]) >= 5 and bool(client.messages[sub_static]))
    (_, urdf), *_ = session.received(sub_urdf, description)
    assert urdf.data.lstrip().startswith('<?xml') and '<robot' in urdf.data
    _, tf = session.received(sub_tf, '/tf')[-1]
    children = {t.child_frame_id for t in tf.transforms}
    for frame in children:      # every moving frame is a link of the URDF
        assert f'<link name="{frame}"' in urdf.data, frame


def test_parameters_are_read_and_set_through_the_node(session: Session) -> None:
    client = session.client
    values = client.parameters([])
    assert values['excitation.amplitude'] == pytest.approx(0.5)
    assert values['absorber.type'] == 'single'
    assert values['foxglove.mode'] == 'serve'
    assert client.set_parameters({'excitation.amplitude': 0.8}) == {
        'excitation.amplitude': pytest.approx(0.8)}
    # What ros2 param get says.
    assert session.observer.get_parameter('excitation.amplitude').double_value == 0.8
    # An integer for a float parameter is taken, as from the command line.
    assert client.set_parameters({'excitation.amplitude': 1})['excitation.amplitude'] == 1.0


def test_a_refused_set_changes_nothing_and_says_why(session: Session) -> None:
    client = session.client
    diagnostics = client.subscribe('/diagnostics')
    statuses = len(client.texts_of('status'))
    # Out of the descriptor's range, then read-only: refused as ros2 param set refuses them.
    assert client.set_parameters({'absorber.restitution': 1.5}) == {
        'absorber.restitution': pytest.approx(0.6)}
    assert client.set_parameters({'absorber.type': 'double'}) == {'absorber.type': 'single'}
    client.pump_until(lambda: len(client.texts_of('status')) >= statuses + 2)
    messages = [t['message'] for t in client.texts_of('status')[statuses:]]
    assert any(m.startswith('absorber.restitution: refused:') for m in messages), messages
    assert any(m.startswith('absorber.type: refused:') and 'read' in m for m in messages)
    assert session.observer.get_parameter('absorber.restitution').double_value == 0.6
    # Counted by the node as refusals by kind, and by the session.
    time.sleep(1.1)
    simulation = session.diagnostic('simulation', diagnostics,
                                    after=len(client.messages[diagnostics]))
    assert int(simulation['refused_parameter_sets_by_range']) >= 1
    assert int(simulation['refused_parameter_sets_by_read_only']) >= 1
    server = session.diagnostic('foxglove server', diagnostics)
    assert int(server['refused_app_parameter_sets']) >= 2


def test_reset_pause_and_step_from_the_app(session: Session) -> None:
    client = session.client
    encoding, payload = client.call_service(f'{NAMESPACE}/{NODE}/reset', cdr_empty())
    assert encoding == 'cdr'
    success, message = decode_bool_string(payload)
    assert success and json.loads(message)['episode'] == 1
    _, payload = client.call_service(f'{NAMESPACE}/{NODE}/pause', cdr_bool(True))
    success, message = decode_bool_string(payload)
    assert success and json.loads(message)['paused'] is True
    # Paused: the server's time stands still; one step moves it by one period.
    client.pump_for(0.3)
    frozen = client.times[-1]
    client.pump_for(0.3)
    assert client.times[-1] == frozen
    _, payload = client.call_service(f'{NAMESPACE}/{NODE}/step', cdr_empty())
    success, message = decode_bool_string(payload)
    assert success, message
    client.pump_until(lambda: client.times[-1] > frozen)
    assert client.times[-1] == frozen + PERIOD_NS
    _, payload = client.call_service(f'{NAMESPACE}/{NODE}/pause', cdr_bool(False))
    assert decode_bool_string(payload)[0]
    # A request that does not decode is the call's failure, with the reason; the node
    # goes on.
    failure = client.call_raw(f'{NAMESPACE}/{NODE}/pause', b'\x00')
    assert isinstance(failure, dict) and 'SetBool' in failure['message'], failure
    assert session.process.poll() is None


def test_excitation_published_from_the_app(session: Session) -> None:
    client = session.client
    diagnostics = client.subscribe('/diagnostics')
    as_json = client.advertise('excitation', 'json', 'std_msgs/msg/Float64MultiArray')
    client.publish(as_json, json.dumps({'data': [0.7, 1.2]}).encode())
    deadline = time.monotonic() + 5.0
    while client.parameters(['excitation.amplitude'])['excitation.amplitude'] != 0.7:
        assert time.monotonic() < deadline, 'the excitation did not arrive'
        time.sleep(0.1)
    assert client.parameters(['excitation.frequency'])['excitation.frequency'] == 1.2
    # The node checks it as any command: one value is refused and counted there.
    client.publish(as_json, json.dumps({'data': [0.7]}).encode())
    # Not a command topic, and not JSON: refused by the session, with a status.
    statuses = len(client.texts_of('status'))
    wrong = client.advertise(f'{NAMESPACE}/joint_states', 'json', 'sensor_msgs/msg/JointState')
    client.publish(wrong, b'{}')
    client.publish(as_json, b'not json')
    client.pump_until(lambda: len(client.texts_of('status')) >= statuses + 2)
    time.sleep(1.1)
    after = len(client.messages[diagnostics])
    simulation = session.diagnostic('simulation', diagnostics, after=after)
    assert int(simulation['refused_commands_excitation']) >= 1
    server = session.diagnostic('foxglove server', diagnostics)
    assert int(server['app_messages']) >= 4 and int(server['refused_app_messages']) >= 2
    assert session.process.poll() is None
    # The same excitation over ROS reaches the same parameters: the observer sees it.
    assert session.observer.get_parameter('excitation.frequency').double_value == 1.2


def test_a_port_in_use_is_one_line_and_exit_2(session: Session) -> None:
    port = session.client.ws.remote_address[1]
    log = session.log.with_name('second.log')
    second = start_sim(log, f'{NAMESPACE}_second', '-p', 'foxglove.mode:=serve',
                       '-p', f'foxglove.port:={port}')
    try:
        assert second.wait(timeout=120) == 2
    finally:
        if second.poll() is None:
            second.kill()
            second.wait()
    output = log.read_text()
    assert 'Traceback' not in output
    assert re.search(rf'error: foxglove.mode serve: cannot listen on 127.0.0.1:{port}: .*'
                     'in use', output.splitlines()[-1]), output


def test_stops_cleanly_and_its_log_opens_in_foxglove(session: Session) -> None:
    client = session.client
    session.process.send_signal(signal.SIGINT)
    assert session.process.wait(timeout=30) == 0, session.output()
    assert 'Traceback' not in session.output()
    with open(session.mcap, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None
        assert reader.get_header().profile == 'ros2'
        channels = summary.channels.values()
        for channel in channels:
            schema = summary.schemas[channel.schema_id]
            assert channel.message_encoding == 'cdr', channel.topic
            assert schema.encoding == 'ros2msg', channel.topic
            # Messages, and the service events of rosbag2's --all-services (<srv>_Event).
            assert re.fullmatch(r'\w+/(msg/\w+|srv/\w+_Event)', schema.name), schema.name
            # rosbag2's channel metadata: what Foxglove shows as the topic's QoS.
            assert 'offered_qos_profiles' in channel.metadata, channel.topic
            # What the live session advertised for the topic is what the log holds.
            live = client.channels.get(channel.topic)
            if live is not None:
                assert (live['schemaName'], live['schema']) == (
                    schema.name, schema.data.decode()), channel.topic
        wanted = {f'{NAMESPACE}/joint_states', '/tf', f'{NAMESPACE}/robot_description'}
        assert {c.topic for c in channels} >= wanted
        # Every message decodes from its schema alone, with Foxglove's own ROS 2 decoder,
        # but the service events: mcap-ros2-support's parser refuses the `_` in
        # `Trigger_Event` (docs/recording.md#service-events; test_recorder_node reads them).
        messages = [c.topic for c in channels if '/srv/' not in
                    summary.schemas[c.schema_id].name]
        decoded = collections.Counter(
            channel.topic for _, channel, _, _ in reader.iter_decoded_messages(
                topics=messages))
    assert decoded[f'{NAMESPACE}/joint_states'] > 100

"""
The installed ``sim`` program as a real process, observed over DDS by this test process.

One node process at real-time factor 1 (config/paper_single.yaml as installed) serves
the tests of this module in order; the last one stops it with SIGINT. The observer
lives in a private rclpy Context on a domain of this module's own, and the node in a
namespace of its own, so that parallel test runs do not hear each other. The
expected names, types and QoS are written out here from docs/node.md, not
taken from the package, so that a change of the interface fails a test.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
import signal
import subprocess
import sys
import time
from typing import Any, Iterator
from xml.etree import ElementTree

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from helpers.node_process import DOMAIN, double, NODE, Observer, stamp_ns, start_sim
import pytest
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import DescribeParameters
from rclpy.impl.implementation_singleton import rclpy_implementation
from rclpy.qos import ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64MultiArray, String
from std_srvs.srv import SetBool, Trigger

NAMESPACE = f'/test_node_process_{os.getpid()}'
RATE = 100.0                 # sim.publish_rate of config/paper_single.yaml
PERIOD_NS = 10_000_000

# docs/node.md: published topics, their types and durability (all reliable).
PUBLISHED = {
    f'{NAMESPACE}/joint_states': ('sensor_msgs/msg/JointState', 'volatile'),
    f'{NAMESPACE}/main_mass/accel': ('sensor_msgs/msg/Imu', 'volatile'),
    f'{NAMESPACE}/impacts': ('std_msgs/msg/Float64MultiArray', 'volatile'),
    f'{NAMESPACE}/impacts/fields': ('std_msgs/msg/String', 'transient_local'),
    f'{NAMESPACE}/robot_description': ('std_msgs/msg/String', 'transient_local'),
    '/clock': ('rosgraph_msgs/msg/Clock', 'volatile'),
    '/diagnostics': ('diagnostic_msgs/msg/DiagnosticArray', 'volatile'),
}
SUBSCRIBED = {
    f'{NAMESPACE}/excitation': 'std_msgs/msg/Float64MultiArray',
    f'{NAMESPACE}/external_force': 'geometry_msgs/msg/WrenchStamped',
}
SERVICES = {
    f'{NAMESPACE}/{NODE}/reset': 'std_srvs/srv/Trigger',
    f'{NAMESPACE}/{NODE}/pause': 'std_srvs/srv/SetBool',
    f'{NAMESPACE}/{NODE}/step': 'std_srvs/srv/Trigger',
}
# Raised while the graph does not know the node yet.
NodeNameNonExistentError = rclpy_implementation.NodeNameNonExistentError

IMPACT_FIELDS = [
    {'name': 't', 'unit': 's'}, {'name': 'stop', 'unit': '-'},
    {'name': 'v_before', 'unit': 'm/s'}, {'name': 'v_after', 'unit': 'm/s'},
    {'name': 'impulse', 'unit': 'N s'}, {'name': 'energy_lost', 'unit': 'J'},
    {'name': 'x', 'unit': 'm'}, {'name': 's', 'unit': 'rad or m'},
    {'name': 'duration', 'unit': 's'}, {'name': 'force_max', 'unit': 'N'},
    {'name': 'penetration_max', 'unit': 'm'},
]


class Rig:
    """The sim process and what the observer has recorded of it since it started."""

    def __init__(self, log: Path) -> None:
        self.log = log
        self.observer = Observer(NAMESPACE)
        self.joints = self.observer.record(JointState, 'joint_states')
        self.accel = self.observer.record(Imu, 'main_mass/accel')
        self.clock = self.observer.record(Clock, '/clock')
        self.impacts = self.observer.record(Float64MultiArray, 'impacts')
        self.diagnostics = self.observer.record(DiagnosticArray, '/diagnostics')
        self.excitation = self.observer.node.create_publisher(
            Float64MultiArray, 'excitation', 10)
        self.force = self.observer.node.create_publisher(WrenchStamped, 'external_force', 10)
        self.process = start_sim(log, NAMESPACE)

    def output(self) -> str:
        return self.log.read_text(errors='replace')

    def diagnostic(self, after_ns: int = 0) -> dict[str, str]:
        """Wait for a diagnostics message received after ``after_ns``; return its values."""
        def ours() -> list[Any]:
            return [s for t, m in self.diagnostics if t > after_ns for s in m.status
                    if s.hardware_id == f'{NAMESPACE}/{NODE}']
        self.observer.spin_until(lambda: bool(ours()), timeout=5.0)
        return {v.key: v.value for v in ours()[-1].values}

    def trigger(self, name: str) -> Any:
        return self.observer.call(Trigger, f'{NODE}/{name}', Trigger.Request())

    def pause(self, data: bool) -> Any:
        return self.observer.call(SetBool, f'{NODE}/pause', SetBool.Request(data=data))


@pytest.fixture(scope='module')
def rig(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Rig]:
    rig = Rig(tmp_path_factory.mktemp('sim') / 'sim.log')
    try:
        # The first start after a build compiles the engine (numba caches it after).
        rig.observer.spin_until(lambda: bool(rig.joints) or rig.process.poll() is not None,
                                timeout=120.0)
        assert rig.process.poll() is None, rig.output()
        yield rig
    finally:
        if rig.process.poll() is None:
            rig.process.kill()
            rig.process.wait()
        rig.observer.close()


def test_names_types_and_qos_of_every_topic_and_service(rig: Rig) -> None:
    node = rig.observer.node

    def published() -> dict[str, list[str]]:
        return dict(node.get_publisher_names_and_types_by_node(NODE, NAMESPACE))

    def discovered() -> bool:
        # Discovery delivers the graph piece by piece: wait for all of it.
        if (NODE, NAMESPACE) not in node.get_node_names_and_namespaces():
            return False
        try:
            subscribed = dict(node.get_subscriber_names_and_types_by_node(NODE, NAMESPACE))
            services = dict(node.get_service_names_and_types_by_node(NODE, NAMESPACE))
        except NodeNameNonExistentError:
            return False
        return (set(PUBLISHED) <= set(published()) and set(SUBSCRIBED) <= set(subscribed)
                and set(SERVICES) <= set(services)
                and all(node.get_publishers_info_by_topic(t) for t in PUBLISHED)
                and all(node.get_subscriptions_info_by_topic(t) for t in SUBSCRIBED))

    rig.observer.spin_until(discovered)
    assert (NODE, NAMESPACE) in node.get_node_names_and_namespaces()
    for topic, (kind, durability) in PUBLISHED.items():
        assert published()[topic] == [kind], topic
        (info,) = [i for i in node.get_publishers_info_by_topic(topic)
                   if i.node_name == NODE and i.node_namespace == NAMESPACE]
        assert info.qos_profile.reliability == ReliabilityPolicy.RELIABLE, topic
        assert info.qos_profile.durability.name.lower() == durability, topic
    subscribed = dict(node.get_subscriber_names_and_types_by_node(NODE, NAMESPACE))
    for topic, kind in SUBSCRIBED.items():
        assert subscribed[topic] == [kind], topic
        (info,) = [i for i in node.get_subscriptions_info_by_topic(topic)
                   if i.node_name == NODE]
        assert info.qos_profile.reliability == ReliabilityPolicy.RELIABLE, topic
    services = dict(node.get_service_names_and_types_by_node(NODE, NAMESPACE))
    for name, kind in SERVICES.items():
        assert services[name] == [kind], name


def test_publishes_at_its_rate_on_the_sample_grid(rig: Rig) -> None:
    rig.observer.spin_for(0.5)
    start = time.monotonic_ns()
    rig.observer.spin_for(3.0)
    end = time.monotonic_ns()
    window = [(t, m) for t, m in rig.joints if start <= t < end]
    # 100 Hz for 3 s, within 2 %.
    assert 294 <= len(window) <= 306, len(window)
    stamps = [stamp_ns(m.header.stamp) for _, m in rig.joints]
    # Every stamp is a sample time k / rate, each one once, none missing.
    assert all(s % PERIOD_NS == 0 for s in stamps)
    assert all(b - a == PERIOD_NS for a, b in zip(stamps, stamps[1:]))
    # Simulated time keeps pace with the wall time.
    span = (stamp_ns(window[-1][1].header.stamp) - stamp_ns(window[0][1].header.stamp))
    assert span / (window[-1][0] - window[0][0]) == pytest.approx(1.0, abs=0.02)
    message = window[-1][1]
    assert list(message.name) == ['main_mass_joint', 'pendulum_joint']
    assert len(message.position) == len(message.velocity) == len(message.effort) == 2
    accel = {stamp_ns(m.header.stamp): m for _, m in rig.accel}
    assert set(stamps[-200:-2]) <= set(accel)
    imu = accel[stamps[-3]]
    assert imu.header.frame_id == 'main_mass'
    assert imu.orientation_covariance[0] == -1.0
    assert imu.angular_velocity_covariance[0] == -1.0
    clock = [stamp_ns(m.clock) for _, m in rig.clock]
    assert clock and all(b >= a for a, b in zip(clock, clock[1:]))
    assert clock[-1] >= stamps[-1] - 2 * PERIOD_NS


def test_latched_topics_reach_a_late_subscriber(rig: Rig) -> None:
    urdf = rig.observer.record(String, 'robot_description', latched=True)
    fields = rig.observer.record(String, 'impacts/fields', latched=True)
    rig.observer.spin_until(lambda: bool(urdf) and bool(fields))
    robot = ElementTree.fromstring(urdf[0][1].data)
    joints = {j.get('name'): j.get('type') for j in robot.findall('joint')}
    assert joints['main_mass_joint'] == 'prismatic'
    assert joints['pendulum_joint'] == 'revolute'
    assert json.loads(fields[0][1].data) == IMPACT_FIELDS


def test_diagnostics_once_a_second(rig: Rig) -> None:
    rig.diagnostic()
    rig.observer.spin_for(3.2)
    ours = [(t, s) for t, m in rig.diagnostics for s in m.status
            if s.hardware_id == f'{NAMESPACE}/{NODE}']
    intervals = [(b - a) / 1e9 for (a, _), (b, _) in zip(ours, ours[1:])]
    assert len(intervals) >= 3 and all(0.7 < i < 1.3 for i in intervals), intervals
    status = ours[-1][1]
    assert status.level == b'\x00', status.message
    values = {v.key: v.value for v in status.values}
    for key in ('sim_time', 'real_time_factor_target', 'real_time_factor_measured',
                'overruns', 'impacts', 'rejected_commands', 'episode'):
        assert key in values, key
    assert float(values['real_time_factor_target']) == 1.0
    assert float(values['real_time_factor_measured']) == pytest.approx(1.0, abs=0.05)
    assert values['episode'] == '0'


def test_bad_commands_and_sets_are_refused_while_publishing_goes_on(rig: Rig) -> None:
    before = rig.diagnostic()
    start = time.monotonic_ns()
    for values in ([1.0], [math.nan, 1.5], [0.5, math.inf], [-0.5, 1.5], [0.5, 0.0]):
        rig.excitation.publish(Float64MultiArray(data=values))
    for force, stamp_s in ((math.nan, 0), (1.0, 1), (1.0, 1_000_000_000)):
        message = WrenchStamped()
        message.wrench.force.x = force
        message.header.stamp.sec = stamp_s
        rig.force.publish(message)
    refusals = {
        'excitation.frequency': double(-1.0),
        'structure.mass': double(0.0),          # below an open bound
        'model.integrator': ParameterValue(type=ParameterType.PARAMETER_STRING,
                                           string_value='euler'),
        'absorber.type': ParameterValue(type=ParameterType.PARAMETER_STRING,
                                        string_value='double'),
    }
    for name, value in refusals.items():
        result = rig.observer.set_parameter(name, value)
        assert not result.successful and result.reason, name
    rig.observer.spin_for(1.5)
    after = rig.diagnostic(after_ns=time.monotonic_ns())
    assert int(after['rejected_commands']) - int(before['rejected_commands']) == 8
    # Each refusal counted once, by kind: the excitation frequency 0 as a refused command;
    # structure.mass = 0 by the validation, the others by rclpy's checks before it.
    expected = {'refused_commands_excitation': 5, 'refused_commands_external_force': 3,
                'refused_parameter_sets': 4, 'refused_parameter_sets_by_validation': 1,
                'refused_parameter_sets_by_range': 1, 'refused_parameter_sets_by_read_only': 2}
    assert {key: int(after[key]) - int(before[key]) for key in expected} == expected
    assert rig.observer.get_parameter('excitation.frequency').double_value == 1.5
    assert rig.observer.get_parameter('excitation.amplitude').double_value == 0.5
    assert rig.observer.get_parameter('structure.mass').double_value == 1.0
    assert rig.observer.get_parameter('absorber.type').string_value == 'single'
    # Publishing went on throughout, sample after sample.
    stamps = [stamp_ns(m.header.stamp) for t, m in rig.joints if t >= start]
    assert len(stamps) >= 150
    assert all(b - a == PERIOD_NS for a, b in zip(stamps, stamps[1:]))
    output = rig.output()
    assert 'excitation: refused' in output and 'external_force: refused' in output


def test_integers_for_floats_and_the_excitation_topic_go_through_parameters(rig: Rig) -> None:
    # What `ros2 param set /…/pendimpact_sim excitation.frequency 2` sends.
    integer = ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=2)
    assert rig.observer.set_parameter('excitation.frequency', integer).successful
    value = rig.observer.get_parameter('excitation.frequency')
    assert (value.type, value.double_value) == (ParameterType.PARAMETER_DOUBLE, 2.0)
    # The topic sets the parameters, so `ros2 param get` tells what is in force.
    rig.excitation.publish(Float64MultiArray(data=[0.4, 1.25]))
    rig.observer.spin_until(
        lambda: rig.observer.get_parameter('excitation.frequency').double_value == 1.25)
    assert rig.observer.get_parameter('excitation.amplitude').double_value == 0.4
    described = rig.observer.call(DescribeParameters, f'{NODE}/describe_parameters',
                                  DescribeParameters.Request(
                                      names=['absorber.type', 'excitation.frequency']))
    structural, frequency = described.descriptors
    assert structural.read_only and not frequency.read_only
    assert '[rad/s]' in frequency.description
    (span,) = frequency.floating_point_range
    assert (span.from_value, span.to_value) == (0.0, 1e4)
    rig.excitation.publish(Float64MultiArray(data=[0.5, 1.5]))
    rig.observer.spin_until(
        lambda: rig.observer.get_parameter('excitation.frequency').double_value == 1.5)


def test_pause_step_resume_and_reset(rig: Rig) -> None:
    response = rig.trigger('step')
    assert not response.success and 'not paused' in response.message
    assert rig.pause(True).success
    rig.observer.spin_for(0.3)
    paused_at = stamp_ns(rig.joints[-1][1].header.stamp)
    count, clocks = len(rig.joints), len(rig.clock)
    rig.observer.spin_for(1.2)
    assert len(rig.joints) == count, 'nothing published while paused'
    frozen = [stamp_ns(m.clock) for _, m in rig.clock[clocks:]]
    assert frozen and set(frozen) == {paused_at}, '/clock frozen, repeated for late joiners'
    for _ in range(3):
        assert rig.trigger('step').success
    rig.observer.spin_until(lambda: len(rig.joints) == count + 3)
    stepped = [stamp_ns(m.header.stamp) for _, m in rig.joints[count:]]
    assert stepped == [paused_at + k * PERIOD_NS for k in (1, 2, 3)]
    assert rig.pause(False).success
    rig.observer.spin_until(lambda: len(rig.joints) > count + 10)
    assert stamp_ns(rig.joints[count + 3][1].header.stamp) == paused_at + 4 * PERIOD_NS

    response = rig.trigger('reset')
    assert response.success and 'episode 1' in response.message
    requested = time.monotonic_ns()
    assert rig.diagnostic(after_ns=requested + 100_000_000)['episode'] == '1'
    # The new episode starts from rest at the vertical: its first sample has barely moved.
    reset_at = round(json.loads(response.message)['t'] * 1e9)
    first = [m for _, m in rig.joints if stamp_ns(m.header.stamp) > reset_at][0]
    assert stamp_ns(first.header.stamp) == reset_at + PERIOD_NS
    assert abs(first.position[0]) < 1e-5 and abs(first.position[1]) < 1e-5
    clock = [stamp_ns(m.clock) for _, m in rig.clock]
    assert all(b >= a for a, b in zip(clock, clock[1:])), '/clock is never rewound'


def test_impacts_one_message_each_at_their_own_time(rig: Rig) -> None:
    rig.observer.spin_until(lambda: len(rig.impacts) >= 2, timeout=20.0)
    times = [m.data[0] for _, m in rig.impacts]
    assert all(b > a for a, b in zip(times, times[1:]))
    last_stamp = stamp_ns(rig.joints[-1][1].header.stamp) / 1e9
    for _, message in rig.impacts:
        t, stop, v_before, v_after, impulse, energy_lost, x, s, *contact = message.data
        # Rigid stops: no duration, peak force or penetration.
        assert len(contact) == 3 and all(math.isnan(v) for v in contact)
        assert stop == 0.0 and v_before < 0.0 and energy_lost >= 0.0 and impulse > 0.0
        # Newton's law with r = 0.6, or 0 when persistent contact begins.
        assert v_after == pytest.approx(-0.6 * v_before) or v_after == 0.0
        assert min(abs(s), abs(s - 2 * math.pi)) < 1e-9 and abs(x) < 10.0
        assert 0.0 < t <= last_stamp + 0.5


def test_sigint_stops_it_with_exit_code_0(rig: Rig) -> None:
    rig.process.send_signal(signal.SIGINT)
    assert rig.process.wait(timeout=20) == 0, rig.output()
    assert 'Traceback' not in rig.output()


# The node's own main(), with a sink that signals its process from inside a tick: rclpy's
# handler shuts the context down there and then, so what the tick publishes next fails.
SIGNAL_IN_A_TICK = """
import os, signal, sys
from pendimpact_ros.node import process
from pendimpact_ros.node import sim_node as node

class SignalInTick:
    outputs = 0

    def on_output(self, output, params, episode):
        self.outputs += 1
        if self.outputs == 20:
            os.kill(os.getpid(), signal.{name})

    def on_command(self, topic, message, sim_time):
        pass

    def close(self):
        pass

start = node.SimNode.__init__

def init(self, **kwargs):
    start(self, **kwargs)
    self.add_sink(SignalInTick())

node.SimNode.__init__ = init
sys.exit(process.main())
"""


@pytest.mark.parametrize('name', ['SIGINT', 'SIGTERM'])
def test_a_signal_in_the_middle_of_a_tick_still_exits_with_0(tmp_path: Path, name: str) -> None:
    env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    result = subprocess.run(
        [sys.executable, '-P', '-c', SIGNAL_IN_A_TICK.format(name=name), '--ros-args',
         '-r', f'__ns:={NAMESPACE}_{name}', '-p', 'sim.real_time_factor:=0.0',
         '-p', 'sim.publish_clock:=false'],
        capture_output=True, text=True, env=env, timeout=120)
    assert result.returncode == 0, result.stderr
    assert 'Traceback' not in result.stderr


PRIORITY_IN_A_TICK = """
import os, signal, sys, threading
from pendimpact_ros.node import process
from pendimpact_ros.node import sim_node as node

class Policies:
    outputs = 0

    def on_output(self, output, params, episode):
        self.outputs += 1
        if self.outputs == 50:
            tasks = os.listdir('/proc/self/task')
            policies = {os.sched_getscheduler(int(t)) for t in tasks}
            print('policies', *sorted(policies), flush=True)
            os.kill(os.getpid(), signal.SIGINT)

    def on_command(self, topic, message, sim_time):
        pass

    def close(self):
        pass

start = node.SimNode.__init__

def init(self, **kwargs):
    start(self, **kwargs)
    self.add_sink(Policies())

node.SimNode.__init__ = init
sys.exit(process.main())
"""


def test_a_realtime_priority_is_set_for_the_whole_node_or_refused_with_a_warning() -> None:
    env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    result = subprocess.run(
        [sys.executable, '-P', '-c', PRIORITY_IN_A_TICK, '--ros-args',
         '-r', f'__ns:={NAMESPACE}_fifo', '-p', 'sim.realtime_priority:=1',
         '-p', 'sim.publish_rate:=1000.0'],
        capture_output=True, text=True, env=env, timeout=120)
    assert result.returncode == 0, result.stderr
    output = result.stdout + result.stderr
    assert 'Traceback' not in output
    (line,) = [line for line in result.stdout.splitlines() if line.startswith('policies')]
    if 'refused' in output:
        assert line.split()[1:] == [str(os.SCHED_OTHER)], output
        assert 'runs at normal priority' in output
    else:
        assert line.split()[1:] == [str(os.SCHED_FIFO)], 'every thread of the node'


BUG_IN_A_TICK = """
import sys
from pendimpact_ros.node import process
from pendimpact_ros.node import sim_node as node

clock = node.SimNode._publish_clock
calls = []

def publish_clock(self):
    calls.append(1)
    if len(calls) == 20:
        raise RuntimeError('a bug in the tick')
    clock(self)

node.SimNode._publish_clock = publish_clock
sys.exit(process.main())
"""


def test_a_bug_in_the_tick_ends_the_node_with_its_error_not_a_silent_hang() -> None:
    env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    result = subprocess.run(
        [sys.executable, '-P', '-c', BUG_IN_A_TICK, '--ros-args', '-r', f'__ns:={NAMESPACE}_bug'],
        capture_output=True, text=True, env=env, timeout=120)
    assert result.returncode != 0
    assert 'the timing thread stopped: RuntimeError: a bug in the tick' in result.stderr
    assert result.stderr.rstrip().endswith('RuntimeError: a bug in the tick')


def test_an_invalid_parameter_ends_it_with_exit_code_2(tmp_path: Path) -> None:
    log = tmp_path / 'bad.log'
    process = start_sim(log, f'{NAMESPACE}_bad', '-p', 'structure.mass:=-1.0')
    try:
        assert process.wait(timeout=60) == 2
    finally:
        if process.poll() is None:
            process.kill()
    lines = log.read_text().strip().splitlines()
    assert len(lines) == 1 and 'structure.mass' in lines[0], lines


def test_a_parameter_file_applies_in_a_namespace_under_the_rules_of_ros(
        tmp_path: Path) -> None:
    # ROS itself applies a `pendimpact_sim:` section only to /pendimpact_sim; the node
    # takes it in any namespace, below what ROS applies: a `/**` section and -p win.
    path = tmp_path / 'rig.yaml'
    path.write_text('pendimpact_sim:\n  ros__parameters:\n'
                    '    sim: {publish_rate: 50.0}\n'
                    '    excitation: {frequency: 1.2, amplitude: 0.6}\n'
                    '    structure: {damping: 0.15}\n'
                    '/**:\n  ros__parameters:\n    structure: {damping: 0.2}\n')
    namespace = f'{NAMESPACE}_file'
    process = start_sim(tmp_path / 'sim.log', namespace, '--params-file', str(path),
                        '-p', 'excitation.amplitude:=0.7')
    observer = Observer(namespace)
    try:
        joints = observer.record(JointState, 'joint_states')
        observer.spin_until(lambda: len(joints) > 5, timeout=120.0)
        values = {name: observer.get_parameter(name).double_value for name in (
            'sim.publish_rate', 'excitation.frequency', 'excitation.amplitude',
            'structure.damping')}
        assert values == {'sim.publish_rate': 50.0, 'excitation.frequency': 1.2,
                          'excitation.amplitude': 0.7, 'structure.damping': 0.2}
        stamps = [stamp_ns(m.header.stamp) for _, m in joints]
        assert all(b - a == 20_000_000 for a, b in zip(stamps, stamps[1:]))
        process.send_signal(signal.SIGINT)
        assert process.wait(timeout=20) == 0
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
        observer.close()

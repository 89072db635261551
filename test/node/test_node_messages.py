"""
Core output as ROS messages (pendimpact_ros.node.messages) and the QoS table (qos).

The expected layout is written out from docs/node.md here, so that a change of
either module that breaks the interface fails.
"""

from __future__ import annotations

from fractions import Fraction
import json

import numpy as np
from pendimpact_ros.core import records as R
from pendimpact_ros.core.params import Params
from pendimpact_ros.core.simulator import Simulator
from pendimpact_ros.node import messages as rm
from pendimpact_ros.node import qos
import pytest
from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy


@pytest.mark.parametrize('rate', [100.0, 1000.0, 300.0, 7.0])
def test_sample_times_land_on_the_nanosecond_grid(rate: float) -> None:
    # Up to about a day of simulated time, where a double still resolves 1e-11 s.
    for k in (0, 1, 7, 12345, 10 ** 6):
        t = k / rate
        expected = round(Fraction(k * 10 ** 9) / Fraction(rate))
        assert rm.to_nanoseconds(t) == expected
        stamp = rm.time_message(t)
        assert stamp.sec * 10 ** 9 + stamp.nanosec == expected
        assert 0 <= stamp.nanosec < 10 ** 9


def test_state_messages_carry_the_sample_columns() -> None:
    simulator = Simulator(Params({'absorber.type': 'single',
                                  'initial.state': [0.1, 0.2, 0.3, 0.4]}), sample_rate=10.0)
    row = simulator.advance_to(0.5).samples.data[-1].tolist()
    messages = rm.StateMessages('single')
    messages.fill(row)
    joints, imu = messages.joint_state, messages.imu
    assert list(joints.name) == ['main_mass_joint', 'pendulum_joint']
    assert list(joints.position) == [row[R.S_X], row[R.S_S]]
    assert list(joints.velocity) == [row[R.S_XD], row[R.S_SD]]
    assert list(joints.effort) == [row[R.S_FORCE], row[R.S_CONTACT]]
    assert (joints.header.stamp.sec, joints.header.stamp.nanosec) == (0, 500_000_000)
    assert imu.header.stamp == joints.header.stamp and imu.header.frame_id == 'main_mass'
    assert imu.linear_acceleration.x == row[R.S_XDD]
    assert imu.linear_acceleration.y == imu.linear_acceleration.z == 0.0
    assert imu.orientation_covariance[0] == imu.angular_velocity_covariance[0] == -1.0
    assert not np.any(imu.linear_acceleration_covariance)
    # Refilled in place: the next sample overwrites every value.
    messages.fill([0.0] * R.NS)
    assert list(joints.position) == [0.0, 0.0] and joints.header.stamp.nanosec == 0


@pytest.mark.parametrize('kind, names', [
    ('none', ['main_mass_joint']),
    ('double', ['main_mass_joint', 'pendulum_joint']),
    ('classical', ['main_mass_joint', 'ball_joint']),
])
def test_joint_names_follow_the_absorber(kind: str, names: list[str]) -> None:
    messages = rm.StateMessages(kind)
    messages.fill([1.0] * R.NS)
    assert list(messages.joint_state.name) == names
    assert len(messages.joint_state.effort) == len(names)


def test_impact_messages_and_their_field_list() -> None:
    simulator = Simulator(Params({'absorber.type': 'single'}))
    events = list(simulator.advance_to(20.0).impacts)
    assert events
    message = rm.impact_message(events[0])
    # A rigid impact has NaN where a compliant contact has its duration, force, penetration.
    np.testing.assert_array_equal(message.data, events[0].message_values())
    assert message.data[0] == events[0].t and message.data[1] == 0.0
    assert json.loads(rm.impact_fields_message().data) == [
        {'name': 't', 'unit': 's'}, {'name': 'stop', 'unit': '-'},
        {'name': 'v_before', 'unit': 'm/s'}, {'name': 'v_after', 'unit': 'm/s'},
        {'name': 'impulse', 'unit': 'N s'}, {'name': 'energy_lost', 'unit': 'J'},
        {'name': 'x', 'unit': 'm'}, {'name': 's', 'unit': 'rad or m'},
        {'name': 'duration', 'unit': 's'}, {'name': 'force_max', 'unit': 'N'},
        {'name': 'penetration_max', 'unit': 'm'}]


def test_impact_messages_name_their_fields_in_their_layout() -> None:
    simulator = Simulator(Params({'absorber.type': 'double'}))
    (event, *_) = simulator.advance_to(20.0).impacts
    message = rm.impact_message(event)
    (dim,) = message.layout.dim
    # One dimension of the true shape, whose label names the values as impacts/fields.
    assert dim.size == dim.stride == len(message.data) == 11
    assert message.layout.data_offset == 0
    fields = [f['name'] for f in json.loads(rm.impact_fields_message().data)]
    assert dim.label.split(',') == fields
    assert dim.label.startswith('t,stop,v_before,v_after,')


def test_excitation_messages_are_labelled_as_the_node_reads_them() -> None:
    two = rm.excitation_message(0.5, 1.5)
    three = rm.excitation_message(0.5, 1.5, 3.0)
    assert list(two.data) == [0.5, 1.5] and list(three.data) == [0.5, 1.5, 3.0]
    assert [(d.label, d.size, d.stride) for d in two.layout.dim] == [
        ('amplitude,frequency', 2, 2)]
    assert three.layout.dim[0].label == 'amplitude,frequency,phase'


def test_clock_message() -> None:
    assert rm.clock_message(12.25).clock.sec == 12
    assert rm.clock_message(12.25).clock.nanosec == 250_000_000


@pytest.mark.parametrize('topic, depth, latched', [
    ('joint_states', 10, False), ('main_mass/accel', 10, False), ('impacts', 100, False),
    ('impacts/fields', 1, True), ('robot_description', 1, True), ('/clock', 1, False),
    # The command queues hold a second at 1 kHz (docs/node.md, issue 9), not DESIGN's 10.
    ('excitation', 1000, False), ('external_force', 1000, False),
    # ros2_control's commands, as deep: the plugin sends one per controller update.
    ('joint_commands', 1000, False),
])
def test_qos_profiles_are_design_section_4(topic: str, depth: int, latched: bool) -> None:
    profile = qos.PROFILES[topic]
    assert profile.reliability == ReliabilityPolicy.RELIABLE
    assert profile.history == HistoryPolicy.KEEP_LAST and profile.depth == depth
    assert profile.durability == (DurabilityPolicy.TRANSIENT_LOCAL if latched
                                  else DurabilityPolicy.VOLATILE)

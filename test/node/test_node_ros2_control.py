"""
ros2_control's topic interface against the installed ``sim``, from a controller here.

The controller (helpers.controllers) does what ros-controls' ``JointStateTopicSystem``
does with the URDF the rig publishes: it takes the topic names from the
``<ros2_control>`` block, reads joint_states best effort, and sends JointState commands
(effort on main_mass_joint) reliable with a queue of 1.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
import signal
import subprocess
import time

from diagnostic_msgs.msg import DiagnosticArray
from helpers.controllers import TopicController
from helpers.node_process import NODE, Observer, stamp_ns, start_sim
from pendimpact_ros.node.joint_commands import REFUSAL_KINDS
from pendimpact_ros.node.messages import time_message
import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

FORCE = 2.0
TIMEOUT = 0.305     # s of simulated time; off the 10 ms sample grid


def last_status(observer: Observer, diagnostics: list[tuple[int, DiagnosticArray]],
                namespace: str, after_ns: int) -> dict[str, str]:
    """Return the values of the node's first status received after ``after_ns``."""
    def found() -> dict[str, str] | None:
        for t, message in diagnostics:
            for status in message.status:
                if t > after_ns and status.hardware_id == f'{namespace}/{NODE}':
                    return {v.key: v.value for v in status.values}
        return None

    observer.spin_until(lambda: found() is not None, timeout=30.0)
    values = found()
    assert values is not None
    return values


def stop(process: subprocess.Popen[bytes]) -> None:
    process.send_signal(signal.SIGINT)
    assert process.wait(timeout=30) == 0


def test_an_effort_controller_drives_the_main_mass_until_its_watchdog(tmp_path: Path) -> None:
    namespace = f'/test_ros2_control_{os.getpid()}'
    process = start_sim(tmp_path / 'sim.log', namespace, '-p', 'excitation.amplitude:=0.0',
                        '-p', f'joint_commands.timeout:={TIMEOUT}')
    observer = Observer(namespace)
    try:
        diagnostics = observer.record(DiagnosticArray, '/diagnostics')
        states = observer.record(JointState, 'joint_states')
        answers = 50
        controller = TopicController(
            observer, lambda s: FORCE if len(controller.sent) < answers else None)
        # The plugin's parameters name the rig's topics in its namespace.
        assert controller.params['joint_commands_topic'] == f'{namespace}/joint_commands'
        assert controller.params['joint_states_topic'] == f'{namespace}/joint_states'
        assert controller.joints == {'main_mass_joint': {
            'command': ['effort'], 'state': ['position', 'velocity', 'effort']}}
        observer.spin_until(lambda: len(controller.sent) >= answers, timeout=30.0)
        last = stamp_ns(controller.sent[-1].header.stamp) / 1e9
        observer.spin_until(lambda: bool(states) and stamp_ns(
            states[-1][1].header.stamp) / 1e9 > last + TIMEOUT + 0.2, timeout=30.0)
        driven = [(stamp_ns(m.header.stamp) / 1e9, m.position[0], m.effort[0])
                  for _, m in states]
        start = next(i for i, (_, _, effort) in enumerate(driven) if effort != 0.0)
        # From the first command on, the force on the main mass is the actuator's alone
        # (no excitation), until the watchdog ends it at the last stamp + the timeout.
        held = [d for d in driven[start:] if d[0] < last + TIMEOUT]
        after = [d for d in driven[start:] if d[0] > last + TIMEOUT]
        assert len(held) >= answers - 5 and after
        assert all(effort == pytest.approx(FORCE, abs=1e-12) for _, _, effort in held)
        assert all(effort == 0.0 for _, _, effort in after)
        assert held[-1][1] > 0.0, 'pushed towards +x'
        status = last_status(observer, diagnostics, namespace, time.monotonic_ns())
        assert status['joint_commands_timeouts'] == '1'
        assert status['joint_commands_effort'] == '0'
        assert 'returned to 0' in status['joint_commands_hold']
        assert status['commands_joint_commands'] == str(len(controller.sent))
        assert status['refused_commands_joint_commands'] == '0'
    finally:
        observer.close()
        stop(process)


def test_every_bad_joint_command_is_refused_and_counted_by_kind(tmp_path: Path) -> None:
    namespace = f'/test_ros2_control_refusals_{os.getpid()}'
    remapped = f'/remapped_{os.getpid()}/commands'
    process = start_sim(tmp_path / 'sim.log', namespace, '-r', f'joint_commands:={remapped}')
    observer = Observer(namespace)
    try:
        diagnostics = observer.record(DiagnosticArray, '/diagnostics')
        controller = TopicController(observer, lambda s: None)
        assert controller.params['joint_commands_topic'] == remapped, 'the remapped name'
        # Deeper than the plugin's queue of 1: the burst below must arrive whole.
        publisher = observer.node.create_publisher(
            JointState, remapped, QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
        observer.spin_until(lambda: publisher.get_subscription_count() > 0
                            and len(controller.states) > 0
                            and stamp_ns(controller.states[-1].header.stamp) > 10**9, 30.0)
        main, pendulum = 'main_mass_joint', 'pendulum_joint'
        wall_clock = time_message(time.time())
        bad = {
            'malformed': [JointState(name=[main], effort=[1.0, 2.0]),
                          JointState(name=[main, main], effort=[1.0, 1.0])],
            'unknown_joint': [JointState(name=['wheel_joint'], effort=[1.0])],
            'position': [JointState(name=[main], position=[0.1])],
            'velocity': [JointState(name=[main], velocity=[0.2])],
            'passive_joint': [JointState(name=[main, pendulum], effort=[0.0, 0.3])],
            'effort': [JointState(name=[main], effort=[math.inf])],
            'stale': [JointState(name=[main], effort=[1.0])],
            'future': [JointState(name=[main], effort=[1.0])],
        }
        bad['stale'][0].header.stamp = time_message(1e-9)
        bad['future'][0].header.stamp = wall_clock
        assert set(bad) == set(REFUSAL_KINDS)
        good = [JointState(name=[main, pendulum], effort=[0.5, math.nan]),
                JointState(name=[main], position=[math.nan], effort=[math.nan])]
        before = last_status(observer, diagnostics, namespace, 0)
        for message in [*good, *(m for messages in bad.values() for m in messages)]:
            publisher.publish(message)
        observer.spin_for(0.3)
        status = last_status(observer, diagnostics, namespace, time.monotonic_ns())
        sent = len(good) + sum(map(len, bad.values()))
        assert int(status['commands_joint_commands']) - int(
            before['commands_joint_commands']) == sent
        for kind, messages in bad.items():
            assert status[f'refused_joint_commands_by_{kind}'] == str(len(messages)), kind
        assert status['refused_commands_joint_commands'] == str(sent - len(good))
        assert int(status['rejected_commands']) == sent - len(good)
        # The last good one (not driven) is in force.
        assert status['joint_commands_effort'] == '0'
    finally:
        observer.close()
        stop(process)

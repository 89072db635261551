"""
The installed ``sim`` recording a run: the log a stopped node leaves behind.

The node runs as a real process with ``record.path`` and ``rerun.mode: save``; this
process sends it an excitation and an external force command over DDS (a private
context, a domain of its own), then stops it with SIGINT or SIGTERM, and reads the files
back with readers we did not write.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
import random
import signal
import subprocess
from typing import Any

from helpers import mcap_readers
import pytest

rclpy = pytest.importorskip('rclpy')

RATE = 200.0
PERIOD_NS = 5_000_000


def _drive(namespace: str, domain: int) -> None:
    """Send the commands, then wait until the node has run 1.5 s and sent a /diagnostics."""
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import WrenchStamped
    from helpers.spinning import spin_until
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    context = Context()
    rclpy.init(context=context, domain_id=domain)
    try:
        node = rclpy.create_node('recorder_test_commander', namespace=namespace,
                                 context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        excitation = node.create_publisher(Float64MultiArray, 'excitation', 10)
        force = node.create_publisher(WrenchStamped, 'external_force', 10)
        joints = node.create_publisher(JointState, 'joint_commands', 10)
        clock: list[float] = [0.0]
        diagnostics: list[Any] = []
        node.create_subscription(
            Clock, '/clock', lambda m: clock.append(m.clock.sec + m.clock.nanosec * 1e-9), 10)
        node.create_subscription(DiagnosticArray, '/diagnostics', diagnostics.append, 10)
        # Waited for on the node's own clock, not for a time of this process: a loaded
        # machine can take seconds to start it.
        spin_until(executor, lambda: excitation.get_subscription_count() > 0
                   and force.get_subscription_count() > 0
                   and joints.get_subscription_count() > 0, timeout=60.0)
        excitation.publish(Float64MultiArray(data=[0.5, 1.4]))
        message = WrenchStamped()
        message.wrench.force.x = 0.25
        force.publish(message)
        # ros2_control's actuator force, recorded as the external force is.
        joints.publish(JointState(name=['main_mass_joint'], effort=[0.75]))
        spin_until(executor, lambda: clock[-1] >= 1.5 and bool(diagnostics), timeout=60.0)
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


@pytest.mark.parametrize('stop', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_a_stopped_node_leaves_a_complete_log(tmp_path: Path, stop: signal.Signals) -> None:
    domain = random.SystemRandom().randrange(1, 102)
    namespace = f'/recorder_{os.getpid()}_{stop.name.lower()}'
    log, views = tmp_path / 'run.mcap', tmp_path / 'run.rrd'
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               CI='1')
    node = subprocess.Popen(
        [str(mcap_readers.program('sim')), '--ros-args', '-r', f'__ns:={namespace}',
         '-p', f'record.path:={log}', '-p', 'rerun.mode:=save', '-p', f'rerun.path:={views}',
         '-p', f'sim.publish_rate:={RATE}'],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
    try:
        _drive(namespace, domain)
    finally:
        node.send_signal(stop)
        try:
            output, _ = node.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            node.kill()
            output, _ = node.communicate()
    # Whatever the exit, the log must be complete: rosbags refuses anything else.
    content = mcap_readers.read_rosbags(log)
    ns = namespace
    expected_types = {
        f'{ns}/joint_states': 'sensor_msgs/msg/JointState',
        f'{ns}/main_mass/accel': 'sensor_msgs/msg/Imu',
        f'{ns}/impacts/fields': 'std_msgs/msg/String',
        f'{ns}/robot_description': 'std_msgs/msg/String',
        f'{ns}/excitation': 'std_msgs/msg/Float64MultiArray',
        f'{ns}/external_force': 'geometry_msgs/msg/WrenchStamped',
        f'{ns}/joint_commands': 'sensor_msgs/msg/JointState',
        '/clock': 'rosgraph_msgs/msg/Clock',
        '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
        '/tf': 'tf2_msgs/msg/TFMessage', '/tf_static': 'tf2_msgs/msg/TFMessage',
        f'{ns}/replay/advance_times': 'std_msgs/msg/Float64MultiArray'}
    types = {t: v for t, v in content.types.items() if t != f'{ns}/impacts'}
    assert types == expected_types, output
    counts = content.counts()
    n = counts[f'{ns}/joint_states']
    assert n >= RATE, output
    assert counts[f'{ns}/main_mass/accel'] == counts['/tf'] == counts['/clock'] == n
    times = content.times[f'{ns}/joint_states']
    assert all(t % PERIOD_NS == 0 for t in times) and times == sorted(set(times))
    assert content.times['/tf'] == content.times['/clock'] == times
    assert counts['/diagnostics'] >= 1
    assert [list(m.data) for m in content.messages[f'{ns}/excitation']] == [[0.5, 1.4]]
    assert [m.wrench.force.x for m in content.messages[f'{ns}/external_force']] == [0.25]
    (command,) = content.messages[f'{ns}/joint_commands']
    assert list(command.name) == ['main_mass_joint'] and list(command.effort) == [0.75]
    assert times[0] <= content.times[f'{ns}/joint_commands'][0] <= times[-1]
    # The commands are logged at the simulated time they arrived.
    assert times[0] <= content.times[f'{ns}/excitation'][0] <= times[-1]
    same, metadata, _ = mcap_readers.read_mcap(log)
    assert same.counts() == counts
    parameters: dict[str, Any] = json.loads(metadata['pendimpact']['parameters'])
    assert parameters['record.path'] == str(log)
    assert parameters['sim.publish_rate'] == RATE
    assert metadata['pendimpact']['namespace'] == namespace
    mcap_readers.check_with_rerun(log, tmp_path)
    # The live view, saved: the same samples.
    verified = mcap_readers.rerun('rrd', 'verify', str(views))
    assert verified.returncode == 0, verified.stdout + verified.stderr
    _, _, rows = mcap_readers.rrd_entities(views)
    assert rows['/structure/x'] == n


def test_an_existing_log_is_refused(tmp_path: Path) -> None:
    log = tmp_path / 'run.mcap'
    log.write_bytes(b'precious')
    env = dict(os.environ, ROS_DOMAIN_ID=str(random.SystemRandom().randrange(1, 102)),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', CI='1')
    done = subprocess.run([str(mcap_readers.program('sim')), '--ros-args',
                           '-p', f'record.path:={log}'], capture_output=True, text=True,
                          timeout=60, env=env, check=False)
    # Bad input, nothing ran (exit 2); allowed with the node's parameter, not an option.
    assert done.returncode == 2
    assert done.stderr.splitlines()[-1] == (f'sim: error: {log} exists: refusing to overwrite '
                                            'it (record.overwrite:=true replaces it)')
    assert log.read_bytes() == b'precious'

"""
Controllers that drive the rig as ros2_control's topic-based hardware interface does.

They follow the conventions of ros-controls' ``JointStateTopicSystem``: the topic names
are the ``joint_commands_topic`` and ``joint_states_topic`` hardware parameters of the
URDF's ``<ros2_control>`` block (read here from ``robot_description``, as a controller
manager given that URDF would); states are read with the sensor-data QoS (best effort),
commands are sent reliable with a queue of 1; a command names each joint of the block
and fills only the arrays of the interfaces it commands (effort), stamped with the
controller's time (here the stamp of the state it answers: simulated time).
"""

from __future__ import annotations

from typing import Callable
from xml.etree import ElementTree

from builtin_interfaces.msg import Time
from helpers.node_process import Observer, stamp_ns
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, qos_profile_sensor_data, QoSProfile,
                       ReliabilityPolicy)
from sensor_msgs.msg import JointState
from std_msgs.msg import String

#: The plugin's command publisher: rclcpp::QoS(1), reliable and volatile.
COMMAND_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)


def hardware(urdf: str) -> tuple[dict[str, str], dict[str, dict[str, list[str]]]]:
    """
    Return the ``<ros2_control>`` block's hardware parameters (plugin included) and joints.

    Joints map to ``{'command': [interfaces], 'state': [interfaces]}``.
    """
    robot = ElementTree.fromstring(urdf)
    (block,) = robot.findall('ros2_control')
    hw = block.find('hardware')
    assert hw is not None
    params = {p.get('name', ''): (p.text or '') for p in hw.findall('param')}
    params['plugin'] = hw.findtext('plugin', '')
    joints = {j.get('name', ''): {
        'command': [c.get('name', '') for c in j.findall('command_interface')],
        'state': [s.get('name', '') for s in j.findall('state_interface')]}
        for j in block.findall('joint')}
    return params, joints


class TopicController:
    """
    An effort controller on the rig, in the observer's node.

    ``law(state)`` returns the effort [N] on main_mass_joint for a received joint state,
    or None to send nothing (the controller has stopped). Each state is answered once,
    by its stamp. ``states_qos`` is the plugin's sensor-data profile unless given.
    """

    def __init__(self, observer: Observer, law: Callable[[JointState], float | None], *,
                 states_qos: QoSProfile = qos_profile_sensor_data) -> None:
        self.observer = observer
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        urdf: list[str] = []

        def on_urdf(msg: String) -> None:
            urdf.append(msg.data)

        sub = observer.node.create_subscription(String, 'robot_description', on_urdf, latched)
        observer.spin_until(lambda: bool(urdf), timeout=30.0)
        observer.node.destroy_subscription(sub)
        self.urdf = urdf[0]
        self.params, self.joints = hardware(self.urdf)
        self.names = list(self.joints)
        self.states: list[JointState] = []
        self.sent: list[JointState] = []
        self._answered: set[int] = set()
        self._law = law
        self.publisher = observer.node.create_publisher(
            JointState, self.params['joint_commands_topic'], COMMAND_QOS)
        self.subscription = observer.node.create_subscription(
            JointState, self.params['joint_states_topic'], self._on_state, states_qos)

    def command(self, effort: float, stamp: Time | None = None) -> JointState:
        """Send ``effort`` [N] on every joint of the block, as the plugin lays it out."""
        msg = JointState(name=self.names, effort=[effort] * len(self.names))
        if stamp is not None:
            msg.header.stamp = stamp
        self.publisher.publish(msg)
        self.sent.append(msg)
        return msg

    def wait_for_rig(self, timeout: float = 30.0) -> None:
        """Wait until both topics are matched with the rig."""
        self.observer.spin_until(lambda: self.publisher.get_subscription_count() > 0
                                 and self.subscription.get_publisher_count() > 0, timeout)

    def start(self, effort: float) -> None:
        """
        Answer the state at t = 0 with ``effort`` unless it has been already.

        The rig publishes it once, at its first tick, which may come before the topics
        matched: a lockstep controller that knows the initial state starts from it.
        """
        if 0 not in self._answered:
            self._answered.add(0)
            self.command(effort)

    def _on_state(self, msg: JointState) -> None:
        self.states.append(msg)
        stamp = stamp_ns(msg.header.stamp)
        if stamp in self._answered:
            return
        effort = self._law(msg)
        if effort is not None:
            self._answered.add(stamp)
            self.command(effort, msg.header.stamp)

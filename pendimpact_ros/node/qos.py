"""
The QoS profiles of the node's topics, built from the one table of them.

The topics, their depths and durabilities are data in :mod:`pendimpact_ros.core.topics`,
which the MCAP recorder reads too (it needs no rclpy); this module turns them into
rclpy profiles for the node and the tests.
"""

from __future__ import annotations

from pendimpact_ros.core.topics import Topic, TOPICS
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy


def profile(topic: Topic) -> QoSProfile:
    """
    Return the reliable keep-last profile ``topic`` offers.

    A latched topic is transient local, so that a subscriber that joins later still
    receives the last message (the URDF and the impact field list are sent once).
    """
    durability = (DurabilityPolicy.TRANSIENT_LOCAL if topic.latched
                  else DurabilityPolicy.VOLATILE)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=topic.depth,
                      reliability=ReliabilityPolicy.RELIABLE, durability=durability)


#: Every topic the node publishes or subscribes, and its profile.
PROFILES: dict[str, QoSProfile] = {
    name: profile(topic) for name, topic in TOPICS.items() if topic.node}
#: /tf and /tf_static, as tf2's broadcasters offer them.
TF = PROFILES['/tf']
TF_STATIC = PROFILES['/tf_static']

#: joint_states and main_mass/accel: the state at every sample.
STATE = PROFILES['joint_states']
#: impacts: one message per impact.
IMPACTS = PROFILES['impacts']
#: impacts/fields and robot_description: published once, kept for late subscribers.
LATCHED = PROFILES['robot_description']
#: /clock: only the newest time matters.
CLOCK = PROFILES['/clock']
#: /diagnostics, at 1 Hz.
DIAGNOSTICS = PROFILES['/diagnostics']
#: excitation and external_force, the commands the node receives.
COMMANDS = PROFILES['excitation']
#: joint_commands, ros2_control's commands: as deep as the others, and reliable, which
#: serves the topic-based hardware interface's reliable publisher of depth 1.
JOINT_COMMANDS = PROFILES['joint_commands']

#: Calls that may wait for an answer on each service (~/reset, ~/pause, ~/step), in its
#: request queue and in its reply queue: a burst of this many concurrent calls is
#: answered in full (a client needs a reply queue as deep to receive them all).
SERVICE_DEPTH = 1000
#: The profile of the node's services: rclpy's default (reliable, volatile) but deeper
#: than its 10, which drops calls of a burst unanswered.
SERVICES = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=SERVICE_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)

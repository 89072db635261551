"""
The node's topics as data: name, message type and offered QoS (docs/node.md).

One table, read by the node (:mod:`pendimpact_ros.node.qos` builds its rclpy profiles
from it) and by the MCAP recorder (which writes the type and the profile into each
channel's metadata), so that a publisher and its log cannot drift apart. It imports
nothing of ROS: the recorder and the log reader run without rclpy.

Every profile is reliable and keep-last; a latched topic is transient local (sent once,
kept for subscribers that join later). Relative names resolve in the node's namespace
(``-r __ns:=/rig1``); ``/clock`` and ``/diagnostics`` are global.
"""

from __future__ import annotations

import dataclasses

from pendimpact_ros.core import records as R
from pendimpact_ros.core.params import NODE_NAME


@dataclasses.dataclass(frozen=True)
class Topic:
    """
    One topic: its type and the QoS its publisher offers.

    Attributes
    ----------
    typename
        Full ROS type name, ``pkg/msg/Type``.
    depth
        History depth (keep last).
    latched
        True for transient local durability (sent once, kept for late subscribers).
    node
        True if the node publishes or subscribes it; False for what only a log would
        hold. (``/tf`` and ``/tf_static`` are the node's where tf2_msgs is installed;
        the recorder computes its own, at every sample.)

    """

    typename: str
    depth: int
    latched: bool = False
    node: bool = True


#: The highest rate a controller may send each command topic at [messages/s] (docs/node.md).
COMMAND_RATE_MAX = 1000
#: The longest wall time the node may leave the commands in their queue [s]: the
#: pacing's MAX_BACKLOG, past which the node drops its backlog (a slip) anyway.
COMMAND_HOLD_MAX = 1.0
#: The depth of the command topics' queues.
COMMAND_DEPTH = int(COMMAND_RATE_MAX * COMMAND_HOLD_MAX)

#: Every topic of the node and of its logs, by the name the node uses.
TOPICS: dict[str, Topic] = {
    # The state at every sample.
    'joint_states': Topic('sensor_msgs/msg/JointState', 10),
    'main_mass/accel': Topic('sensor_msgs/msg/Imu', 10),
    # One message per impact; impacts can come in bursts (a Zeno sequence that ends in
    # contact), hence the deeper queue.
    'impacts': Topic('std_msgs/msg/Float64MultiArray', 100),
    # Published once, kept for late subscribers.
    'impacts/fields': Topic('std_msgs/msg/String', 1, latched=True),
    'robot_description': Topic('std_msgs/msg/String', 1, latched=True),
    # Only the newest time matters. rclpy's time source subscribes best effort, which a
    # reliable publisher serves.
    '/clock': Topic('rosgraph_msgs/msg/Clock', 1),
    # At 1 Hz.
    '/diagnostics': Topic('diagnostic_msgs/msg/DiagnosticArray', 10),
    # The commands the node receives: a queue for COMMAND_RATE_MAX messages a second
    # for COMMAND_HOLD_MAX s, the longest the executor may go without taking them (a
    # longer stall drops the pacing backlog too), so that none is lost at that rate.
    'excitation': Topic('std_msgs/msg/Float64MultiArray', COMMAND_DEPTH),
    'external_force': Topic('geometry_msgs/msg/WrenchStamped', COMMAND_DEPTH),
    # ros2_control's topic-based hardware interface (JointStateTopicSystem) sends its
    # commands here, at the controller manager's update rate; in lockstep each one is a
    # step. The name the node subscribes is the parameter joint_commands.topic (and any
    # remapping); logs keep it under this one.
    'joint_commands': Topic('sensor_msgs/msg/JointState', COMMAND_DEPTH),
    # As tf2's broadcasters offer them: depth 100; static transforms latched. The node
    # publishes them where tf2_msgs is installed (node/tf_publisher.py); a log always has
    # them, computed by the recorder.
    '/tf': Topic('tf2_msgs/msg/TFMessage', 100),
    '/tf_static': Topic('tf2_msgs/msg/TFMessage', 1, latched=True),
    # Service introspection (services.introspection): rclpy publishes an event when a
    # request is received and when its response is sent, of rosidl's `<srv>_Event`
    # types. Deep enough for a burst of calls (node.qos.SERVICE_DEPTH).
    **{f'{name}/_service_event': Topic(f'std_srvs/srv/{srv}_Event', 1000)
       for name, srv in (('~/reset', 'Trigger'), ('~/pause', 'SetBool'),
                         ('~/step', 'Trigger'))},
    # Only in a log: the simulated times [s] the node advanced the engine to, in order
    # (float64, exact), one message per batch written, stamped with the time the batch
    # starts at. The integrator stops at each, so a replay needs them to take the same
    # steps (docs/replay.md).
    'replay/advance_times': Topic('std_msgs/msg/Float64MultiArray', 10, node=False),
}

#: The node's services, by name, and the service event topics that introspection adds.
SERVICE_EVENT_TOPICS = {name: f'{name}/_service_event' for name in
                        ('~/reset', '~/pause', '~/step')}


#: What joint_states carries of each joint, as sample columns (position, velocity,
#: effort): the main mass's joint first, then the absorber's if there is one (the names
#: are :func:`pendimpact_ros.core.geometry.joint_names`).
JOINT_STATE_COLUMNS = ((R.S_X, R.S_XD, R.S_FORCE), (R.S_S, R.S_SD, R.S_CONTACT))
#: The sample column of main_mass/accel's linear_acceleration.x.
ACCEL_COLUMN = R.S_XDD

#: The values of an ``excitation`` command, in order, with their units: the first two, or
#: all three (docs/node.md).
EXCITATION_FIELDS = (('amplitude', 'N'), ('frequency', 'rad/s'), ('phase', 'rad'))
#: The separator of the names in a Float64MultiArray's one layout label.
LABEL_SEPARATOR = ','


def impacts_label() -> str:
    """Return the layout label of an ``impacts`` message: its field names, in order."""
    return LABEL_SEPARATOR.join(name for name, _ in R.ImpactEvent.FIELDS)


def excitation_label(count: int) -> str:
    """Return the layout label of an ``excitation`` command of ``count`` (2 or 3) values."""
    return LABEL_SEPARATOR.join(name for name, _ in EXCITATION_FIELDS[:count])


def excitation_label_error(label: str, count: int) -> str | None:
    """
    Say what is wrong with the layout label of an ``excitation`` command, or None.

    An unlabelled command (``label`` empty) is taken as it is. A labelled one must name
    its values as :func:`excitation_label` does: a command that says
    ``frequency,amplitude`` means something other than what the node would apply.
    """
    parts = [part.strip() for part in label.split(LABEL_SEPARATOR)]
    if not any(parts) or count not in (2, 3):
        return None
    expected = excitation_label(count)
    if LABEL_SEPARATOR.join(parts) != expected:
        return f'its layout label is {label!r}: the values must be {expected}, in that order'
    return None


def resolve(name: str, namespace: str = '') -> str:
    """
    Return the absolute topic name of ``name`` in ``namespace`` (``'/rig1'`` or ``''``).

    ``~/`` is the node's private namespace: ``~/reset`` is ``/rig1/pendimpact_sim/reset``.
    """
    if name.startswith('/'):
        return name
    if name.startswith('~/'):
        return resolve(f'{NODE_NAME}/{name[2:]}', namespace)
    ns = namespace.strip('/')
    return f'/{ns}/{name}' if ns else f'/{name}'

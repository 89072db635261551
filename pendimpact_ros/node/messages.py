"""
Core output as ROS messages: samples to JointState and Imu, impacts to Float64MultiArray.

The node publishes these, and whatever else turns the core's output into messages (the
MCAP recorder) should build them here too, so that a log holds exactly what the topics
carry. Every message is stamped with simulated time.

The state messages are built once and refilled for every sample (the node publishes up
to thousands a second, and building a message costs more than filling one); a publisher
serializes a message when it publishes, so refilling it afterwards is safe.
"""

from __future__ import annotations

from typing import Any, Sequence

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from pendimpact_ros.core import records as R
from pendimpact_ros.core.geometry import joint_names, MAIN_MASS_LINK
from pendimpact_ros.core.records import (
    impact_fields_json, ImpactEvent, NS_PER_S, to_nanoseconds)
from pendimpact_ros.core.topics import (
    ACCEL_COLUMN, excitation_label, impacts_label, JOINT_STATE_COLUMNS)
from pendimpact_ros.sinks.worker import SinkStatus
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout, String

#: Frame of the virtual accelerometer: the main mass link of the URDF.
ACCEL_FRAME = MAIN_MASS_LINK


def set_stamp(stamp: Time, t: float) -> None:
    """Write simulated time ``t`` [s] into ``stamp`` (a builtin_interfaces/Time)."""
    sec, nanosec = divmod(to_nanoseconds(t), NS_PER_S)
    stamp.sec = sec
    stamp.nanosec = nanosec


def service_events(srv_type: Any, request: Any, response: Any, t: float,
                   sequence: int) -> tuple[Any, Any]:
    """
    Return the two events of one call of a service of ``srv_type``, stamped ``t`` [s].

    What rclpy's introspection (with contents) publishes on ``<service>/_service_event``
    when the service receives a request and when it sends the response, but stamped with
    simulated time, numbered ``sequence`` by the node (rclpy numbers per client), and
    with a zero client id (a callback does not see the client's).
    """
    events = []
    for kind, requests, responses in (('REQUEST_RECEIVED', [request], []),
                                      ('RESPONSE_SENT', [], [response])):
        event = srv_type.Event(request=requests, response=responses)
        event.info.event_type = getattr(type(event.info), kind)
        set_stamp(event.info.stamp, t)
        event.info.sequence_number = sequence
        events.append(event)
    return events[0], events[1]


def time_message(t: float) -> Time:
    """Return simulated time ``t`` [s] as a builtin_interfaces/Time."""
    stamp = Time()
    set_stamp(stamp, t)
    return stamp


def stamp_seconds(stamp: Time) -> float:
    """Return a builtin_interfaces/Time in seconds."""
    return float(stamp.sec) + float(stamp.nanosec) * 1e-9


class StateMessages:
    """
    The joint_states and main_mass/accel messages of one sample, refilled in place.

    JointState: position [m, rad or m], velocity, effort [N on the main mass (excitation
    plus external force), N m or N: the stop's contact torque or force on the absorber].
    Imu: linear_acceleration.x = d2x/dt2 [m/s^2]; orientation and angular velocity are
    not provided (covariance[0] = -1), the acceleration covariance is unknown (zeros).
    """

    def __init__(self, absorber_type: str) -> None:
        names = joint_names(absorber_type)
        zeros = [0.0] * len(names)
        self.joint_state = JointState(name=names, position=zeros, velocity=zeros,
                                      effort=zeros)
        self.imu = Imu()
        self.imu.header.frame_id = ACCEL_FRAME
        self.imu.orientation_covariance[0] = -1.0
        self.imu.angular_velocity_covariance[0] = -1.0
        self._columns = JOINT_STATE_COLUMNS[:len(names)]
        # Bound once: attribute look-ups through the generated message classes cost
        # more than the arithmetic they feed.
        self._position = self.joint_state.position
        self._velocity = self.joint_state.velocity
        self._effort = self.joint_state.effort
        self._js_stamp = self.joint_state.header.stamp
        self._imu_stamp = self.imu.header.stamp
        self._accel = self.imu.linear_acceleration

    def fill(self, row: Sequence[float]) -> None:
        """Fill both messages from one sample row (columns ``records.S_*``)."""
        sec, nanosec = divmod(to_nanoseconds(row[R.S_T]), NS_PER_S)
        stamp = self._js_stamp
        stamp.sec = sec
        stamp.nanosec = nanosec
        stamp = self._imu_stamp
        stamp.sec = sec
        stamp.nanosec = nanosec
        position, velocity, effort = self._position, self._velocity, self._effort
        for i, (p, v, e) in enumerate(self._columns):
            position[i] = row[p]
            velocity[i] = row[v]
            effort[i] = row[e]
        self._accel.x = row[ACCEL_COLUMN]


def labelled_layout(label: str, size: int) -> MultiArrayLayout:
    """
    Return the layout of a one-dimensional array of ``size`` named values.

    One dimension, as the values are (a list of ``size``, stride ``size``), whose label
    names them in order, comma-separated: ``ros2 topic echo`` and Foxglove then show the
    names with every message, and a consumer that reads the layout's shape still finds
    the true one (a dimension per value would make it a 1 x 1 x ... array).
    """
    return MultiArrayLayout(dim=[MultiArrayDimension(label=label, size=size, stride=size)],
                            data_offset=0)


def impact_message(event: ImpactEvent) -> Float64MultiArray:
    """Return the ``impacts`` message of one impact (fields in ImpactEvent.FIELDS order)."""
    values = event.message_values()
    return Float64MultiArray(layout=labelled_layout(impacts_label(), len(values)),
                             data=values)


def excitation_message(amplitude: float, frequency: float,
                       phase: float | None = None) -> Float64MultiArray:
    """Return an ``excitation`` command [amplitude N, frequency rad/s(, phase rad)], labelled."""
    values = [amplitude, frequency] + ([] if phase is None else [phase])
    return Float64MultiArray(layout=labelled_layout(excitation_label(len(values)),
                                                    len(values)), data=values)


def impact_fields_message() -> String:
    """Return the ``impacts/fields`` message: a JSON list of {"name", "unit"} objects."""
    return String(data=impact_fields_json())


def clock_message(t: float) -> Clock:
    """Return simulated time ``t`` [s] as a /clock message."""
    return Clock(clock=time_message(t))


_LEVELS = {'ok': DiagnosticStatus.OK, 'warn': DiagnosticStatus.WARN,
           'error': DiagnosticStatus.ERROR}


def sink_diagnostic(status: SinkStatus, node_name: str) -> DiagnosticStatus:
    """Return the /diagnostics status of one sink (``NODE: recorder``, ``NODE: rerun view``)."""
    return DiagnosticStatus(
        level=_LEVELS[status.level], name=f'{node_name}: {status.name}',
        message=status.message, hardware_id=f'{node_name}/{status.name.replace(" ", "_")}',
        values=[KeyValue(key=k, value=v) for k, v in status.values().items()])

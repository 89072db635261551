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

from typing import Sequence

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from pendimpact_ros.core import records as R
from pendimpact_ros.core.records import (
    impact_fields_json, ImpactEvent, NS_PER_S, to_nanoseconds)
from pendimpact_ros.sinks.worker import SinkStatus
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64MultiArray, String

MAIN_MASS_JOINT = 'main_mass_joint'
PENDULUM_JOINT = 'pendulum_joint'
BALL_JOINT = 'ball_joint'
#: Frame of the virtual accelerometer: the main mass link of the URDF.
ACCEL_FRAME = 'main_mass'


def joint_names(absorber_type: str) -> list[str]:
    """Return the joint names of joint_states for an ``absorber.type``."""
    if absorber_type in ('single', 'double'):
        return [MAIN_MASS_JOINT, PENDULUM_JOINT]
    if absorber_type == 'classical':
        return [MAIN_MASS_JOINT, BALL_JOINT]
    return [MAIN_MASS_JOINT]


def set_stamp(stamp: Time, t: float) -> None:
    """Write simulated time ``t`` [s] into ``stamp`` (a builtin_interfaces/Time)."""
    sec, nanosec = divmod(to_nanoseconds(t), NS_PER_S)
    stamp.sec = sec
    stamp.nanosec = nanosec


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
        self._two = len(names) == 2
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
        self._position[0] = row[R.S_X]
        self._velocity[0] = row[R.S_XD]
        self._effort[0] = row[R.S_FORCE]
        if self._two:
            self._position[1] = row[R.S_S]
            self._velocity[1] = row[R.S_SD]
            self._effort[1] = row[R.S_CONTACT]
        self._accel.x = row[R.S_XDD]


def impact_message(event: ImpactEvent) -> Float64MultiArray:
    """Return the ``impacts`` message of one impact (fields in ImpactEvent.FIELDS order)."""
    return Float64MultiArray(data=event.message_values())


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

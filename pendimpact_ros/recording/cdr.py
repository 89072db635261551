"""
CDR encoding of the message types this package writes to MCAP logs.

ROS 2 payloads in MCAP are XCDR1, little endian: a 4-byte encapsulation header
(``00 01 00 00``), then the fields in declaration order. An n-byte primitive is aligned
to n bytes counted from the end of the header (float64 to 8), a string is a uint32
length (bytes + 1), the UTF-8 bytes and a NUL, a sequence is a uint32 count and its
elements, a fixed array has no count. Nothing is padded after the last field.

rclpy's ``serialize_message`` is not used: on the Jazzy wheels it leaves 4 or 8 bytes
of padding after a message whose last ``float64[]`` is empty, which ``rosbags`` rejects
(docs/recording.md), it writes uninitialised bytes into alignment gaps, and it would
make every log need rclpy. These encoders write the bytes ``rosbags`` writes.

The encoders are duck-typed: they read fields by their ROS names, so they accept rclpy
messages, ``rosbags`` dataclasses and :class:`types.SimpleNamespace` trees alike.
"""

from __future__ import annotations

from struct import Struct
from typing import Any, Callable, Sequence

HEADER = b'\x00\x01\x00\x00'
_U32 = Struct('<I').pack
_TIME = Struct('<iI').pack
_VEC3 = Struct('<3d').pack
_QUAT = Struct('<4d').pack
_COV9 = Struct('<9d').pack
_ZEROS = b'\x00' * 8


def _align(buf: bytearray, n: int) -> None:
    # Offsets count from the end of the encapsulation header.
    rem = (len(buf) - 4) % n
    if rem:
        buf += _ZEROS[:n - rem]


def _u32(buf: bytearray, value: int) -> None:
    _align(buf, 4)
    buf += _U32(value)


def _string(buf: bytearray, text: str) -> None:
    data = text.encode('utf-8')
    _u32(buf, len(data) + 1)
    buf += data
    buf += b'\x00'


def _float64_seq(buf: bytearray, values: Sequence[float]) -> None:
    count = len(values)
    _u32(buf, count)
    if count:
        _align(buf, 8)
        buf += Struct(f'<{count}d').pack(*values)


def _time(buf: bytearray, stamp: Any) -> None:
    _align(buf, 4)
    buf += _TIME(stamp.sec, stamp.nanosec)


def _header(buf: bytearray, header: Any) -> None:
    _time(buf, header.stamp)
    _string(buf, header.frame_id)


def _vector3(buf: bytearray, v: Any) -> None:
    _align(buf, 8)
    buf += _VEC3(v.x, v.y, v.z)


def _quaternion(buf: bytearray, q: Any) -> None:
    _align(buf, 8)
    buf += _QUAT(q.x, q.y, q.z, q.w)


def _covariance(buf: bytearray, values: Sequence[float]) -> None:
    _align(buf, 8)
    buf += _COV9(*values)


def joint_state(msg: Any) -> bytes:
    """Encode a sensor_msgs/msg/JointState."""
    buf = bytearray(HEADER)
    _header(buf, msg.header)
    _u32(buf, len(msg.name))
    for name in msg.name:
        _string(buf, name)
    _float64_seq(buf, msg.position)
    _float64_seq(buf, msg.velocity)
    _float64_seq(buf, msg.effort)
    return bytes(buf)


def imu(msg: Any) -> bytes:
    """Encode a sensor_msgs/msg/Imu."""
    buf = bytearray(HEADER)
    _header(buf, msg.header)
    _quaternion(buf, msg.orientation)
    _covariance(buf, msg.orientation_covariance)
    _vector3(buf, msg.angular_velocity)
    _covariance(buf, msg.angular_velocity_covariance)
    _vector3(buf, msg.linear_acceleration)
    _covariance(buf, msg.linear_acceleration_covariance)
    return bytes(buf)


def float64_multi_array(msg: Any) -> bytes:
    """Encode a std_msgs/msg/Float64MultiArray."""
    buf = bytearray(HEADER)
    _u32(buf, len(msg.layout.dim))
    for dim in msg.layout.dim:
        _string(buf, dim.label)
        _u32(buf, dim.size)
        _u32(buf, dim.stride)
    _u32(buf, msg.layout.data_offset)
    _float64_seq(buf, msg.data)
    return bytes(buf)


def string(msg: Any) -> bytes:
    """Encode a std_msgs/msg/String."""
    buf = bytearray(HEADER)
    _string(buf, msg.data)
    return bytes(buf)


def clock(msg: Any) -> bytes:
    """Encode a rosgraph_msgs/msg/Clock."""
    buf = bytearray(HEADER)
    _time(buf, msg.clock)
    return bytes(buf)


def diagnostic_array(msg: Any) -> bytes:
    """Encode a diagnostic_msgs/msg/DiagnosticArray."""
    buf = bytearray(HEADER)
    _header(buf, msg.header)
    _u32(buf, len(msg.status))
    for status in msg.status:
        # `byte` fields are bytes of length 1 in rclpy and ints elsewhere.
        level = status.level
        buf += level if isinstance(level, bytes) else bytes((int(level),))
        _string(buf, status.name)
        _string(buf, status.message)
        _string(buf, status.hardware_id)
        _u32(buf, len(status.values))
        for pair in status.values:
            _string(buf, pair.key)
            _string(buf, pair.value)
    return bytes(buf)


def wrench_stamped(msg: Any) -> bytes:
    """Encode a geometry_msgs/msg/WrenchStamped."""
    buf = bytearray(HEADER)
    _header(buf, msg.header)
    _vector3(buf, msg.wrench.force)
    _vector3(buf, msg.wrench.torque)
    return bytes(buf)


def tf_message(msg: Any) -> bytes:
    """Encode a tf2_msgs/msg/TFMessage (there is no tf2_msgs wheel to build one)."""
    buf = bytearray(HEADER)
    _u32(buf, len(msg.transforms))
    for transform in msg.transforms:
        _header(buf, transform.header)
        _string(buf, transform.child_frame_id)
        _vector3(buf, transform.transform.translation)
        _quaternion(buf, transform.transform.rotation)
    return bytes(buf)


#: Encoder of each supported type, by its full ROS name.
ENCODERS: dict[str, Callable[[Any], bytes]] = {
    'sensor_msgs/msg/JointState': joint_state,
    'sensor_msgs/msg/Imu': imu,
    'std_msgs/msg/Float64MultiArray': float64_multi_array,
    'std_msgs/msg/String': string,
    'rosgraph_msgs/msg/Clock': clock,
    'diagnostic_msgs/msg/DiagnosticArray': diagnostic_array,
    'geometry_msgs/msg/WrenchStamped': wrench_stamped,
    'tf2_msgs/msg/TFMessage': tf_message,
}


def encode(typename: str, msg: Any) -> bytes:
    """
    Return the CDR payload of ``msg``, a message of type ``typename``.

    Raises
    ------
    KeyError
        If ``typename`` (e.g. ``'sensor_msgs/msg/JointState'``) is not in :data:`ENCODERS`.

    """
    return ENCODERS[typename](msg)

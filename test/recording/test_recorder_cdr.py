"""The CDR encoder against rosbags' serializer and rclpy's deserializer, and the schemas."""

from __future__ import annotations

import json
from pathlib import Path
import random
from typing import Any, Callable

import numpy as np
from pendimpact_ros.recording import cdr
from pendimpact_ros.recording import msgdefs
import pytest

typesys = pytest.importorskip('rosbags.typesys')
STORE = typesys.get_typestore(typesys.Stores.ROS2_JAZZY)
T = STORE.types


def _text(rng: random.Random) -> str:
    # Empty, ASCII and non-ASCII strings move the alignment of what follows.
    alphabet = 'abcXYZ_/ 0é∂漢'
    return ''.join(rng.choice(alphabet) for _ in range(rng.choice((0, 1, 2, 3, 5, 11))))


def _floats(rng: random.Random, n: int | None = None) -> np.ndarray:
    count = rng.choice((0, 1, 2, 3)) if n is None else n
    return np.array([rng.uniform(-1e6, 1e6) for _ in range(count)], dtype=np.float64)


def _header(rng: random.Random) -> Any:
    stamp = T['builtin_interfaces/msg/Time'](
        sec=rng.randint(-2**31, 2**31 - 1), nanosec=rng.randint(0, 999_999_999))
    return T['std_msgs/msg/Header'](stamp=stamp, frame_id=_text(rng))


def _vector3(rng: random.Random) -> Any:
    return T['geometry_msgs/msg/Vector3'](*_floats(rng, 3))


def _quaternion(rng: random.Random) -> Any:
    return T['geometry_msgs/msg/Quaternion'](*_floats(rng, 4))


def _joint_state(rng: random.Random) -> Any:
    return T['sensor_msgs/msg/JointState'](
        header=_header(rng), name=[_text(rng) for _ in range(rng.choice((0, 1, 2)))],
        position=_floats(rng), velocity=_floats(rng), effort=_floats(rng))


def _imu(rng: random.Random) -> Any:
    return T['sensor_msgs/msg/Imu'](
        header=_header(rng), orientation=_quaternion(rng),
        orientation_covariance=_floats(rng, 9), angular_velocity=_vector3(rng),
        angular_velocity_covariance=_floats(rng, 9), linear_acceleration=_vector3(rng),
        linear_acceleration_covariance=_floats(rng, 9))


def _multi_array(rng: random.Random) -> Any:
    dimension = T['std_msgs/msg/MultiArrayDimension']
    dims = [dimension(label=_text(rng), size=rng.randint(0, 9), stride=rng.randint(0, 99))
            for _ in range(rng.choice((0, 1, 2)))]
    layout = T['std_msgs/msg/MultiArrayLayout'](dim=dims, data_offset=rng.randint(0, 5))
    return T['std_msgs/msg/Float64MultiArray'](layout=layout, data=_floats(rng))


def _string(rng: random.Random) -> Any:
    return T['std_msgs/msg/String'](data=_text(rng))


def _clock(rng: random.Random) -> Any:
    return T['rosgraph_msgs/msg/Clock'](clock=_header(rng).stamp)


def _diagnostics(rng: random.Random) -> Any:
    pair = T['diagnostic_msgs/msg/KeyValue']
    status_type = T['diagnostic_msgs/msg/DiagnosticStatus']
    status = [
        status_type(level=rng.randint(0, 3), name=_text(rng), message=_text(rng),
                    hardware_id=_text(rng),
                    values=[pair(key=_text(rng), value=_text(rng))
                            for _ in range(rng.choice((0, 2)))])
        for _ in range(rng.choice((0, 1, 2)))]
    return T['diagnostic_msgs/msg/DiagnosticArray'](header=_header(rng), status=status)


def _wrench(rng: random.Random) -> Any:
    wrench = T['geometry_msgs/msg/Wrench'](force=_vector3(rng), torque=_vector3(rng))
    return T['geometry_msgs/msg/WrenchStamped'](header=_header(rng), wrench=wrench)


def _tf(rng: random.Random) -> Any:
    stamped, transform = T['geometry_msgs/msg/TransformStamped'], T['geometry_msgs/msg/Transform']
    transforms = [
        stamped(header=_header(rng), child_frame_id=_text(rng),
                transform=transform(translation=_vector3(rng), rotation=_quaternion(rng)))
        for _ in range(rng.choice((0, 1, 2)))]
    return T['tf2_msgs/msg/TFMessage'](transforms=transforms)


MAKERS: dict[str, Callable[[random.Random], Any]] = {
    'sensor_msgs/msg/JointState': _joint_state,
    'sensor_msgs/msg/Imu': _imu,
    'std_msgs/msg/Float64MultiArray': _multi_array,
    'std_msgs/msg/String': _string,
    'rosgraph_msgs/msg/Clock': _clock,
    'diagnostic_msgs/msg/DiagnosticArray': _diagnostics,
    'geometry_msgs/msg/WrenchStamped': _wrench,
    'tf2_msgs/msg/TFMessage': _tf,
}


def test_every_encoder_is_tested() -> None:
    assert set(MAKERS) == set(cdr.ENCODERS) == set(msgdefs.TYPES)


@pytest.mark.parametrize('typename', sorted(MAKERS))
def test_bytes_equal_rosbags(typename: str) -> None:
    rng = random.Random(typename)
    for _ in range(300):
        msg = MAKERS[typename](rng)
        assert cdr.encode(typename, msg) == bytes(STORE.serialize_cdr(msg, typename))


def test_rclpy_reads_what_we_write() -> None:
    serialization = pytest.importorskip('rclpy.serialization')
    sensor_msgs = pytest.importorskip('sensor_msgs.msg')
    # The case rclpy's own serializer pads wrongly: empty float64[] at the end.
    msg = sensor_msgs.JointState(name=['a'], position=[1.0])
    msg.header.stamp.sec = 3
    data = cdr.joint_state(msg)
    assert len(data) == 52 < len(serialization.serialize_message(msg))
    back = serialization.deserialize_message(data, sensor_msgs.JointState)
    assert back == msg


@pytest.mark.parametrize('typename', msgdefs.TYPES)
def test_schema_texts_give_the_type_hashes(typename: str) -> None:
    # rosbags parses the shipped text and hashes the definitions it finds: the same hash
    # must come out, so the text is complete and the hash belongs to it.
    definition = msgdefs.definition(typename)
    assert definition.encoding == 'ros2msg'
    assert definition.type_hash == STORE.hash_rihs01(typename)
    types = typesys.get_types_from_msg(definition.text, typename)
    store = typesys.get_typestore(typesys.Stores.EMPTY)
    store.register(types)
    assert store.hash_rihs01(typename) == definition.type_hash


def test_shipped_schemas_match_the_installed_packages() -> None:
    missing = [t for t in msgdefs.TYPES if t != 'tf2_msgs/msg/TFMessage' and not any(
        (d / t.split('/')[0] / 'msg').is_dir() for d in msgdefs.share_dirs())]
    if missing:
        pytest.skip(f'message packages not installed here: {missing}')
    shipped = json.loads(Path(msgdefs.DATA_FILE).read_text(encoding='utf-8'))
    assert shipped == msgdefs.build()


def test_schema_layout_is_rosbag2s() -> None:
    text = msgdefs.definition('sensor_msgs/msg/Imu').text
    separator = '\n' + '=' * 80 + '\n'
    # Dependencies in sorted order, each once, introduced by 80 '=' and MSG: pkg/Type.
    sections = text.split(separator)
    assert [s.split('\n', 1)[0] for s in sections[1:]] == [
        'MSG: geometry_msgs/Quaternion', 'MSG: geometry_msgs/Vector3', 'MSG: std_msgs/Header',
        'MSG: builtin_interfaces/Time']

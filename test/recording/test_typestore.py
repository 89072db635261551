"""
The message types of the logs (recording/typestore.py), against what ROS itself says.

rosbags writes the payloads and the schemas; the checks are rclpy's own deserializer
(which reads what we write and gives back the message), the type hashes rosidl wrote into
the installed message packages, and the type descriptions there.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
import pickle
import random
import sys
from types import SimpleNamespace
from typing import Any, Callable

import numpy as np
from pendimpact_ros.core.topics import TOPICS
from pendimpact_ros.recording import typestore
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


def _installed(typename: str, suffix: str) -> Path | None:
    """Return the file rosidl installed for ``typename`` (``.json``, ``.msg``), or None."""
    package, _, name = typename.split('/')
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    for prefix in [*prefixes, sys.prefix]:
        path = Path(prefix) / 'share' / package / 'msg' / f'{name}{suffix}'
        if path.is_file():
            return path
    return None


def _rclpy_class(typename: str) -> Any:
    package, _, name = typename.split('/')
    module = pytest.importorskip(f'{package}.msg')
    return getattr(module, name)


def _namespace(message: Any) -> Any:
    """Return a rosbags message as a SimpleNamespace tree with lists for arrays."""
    if hasattr(message, '__msgtype__'):
        return SimpleNamespace(**{name: _namespace(getattr(message, name))
                                  for name in message.__dataclass_fields__})
    if isinstance(message, np.ndarray):
        return message.tolist()
    if isinstance(message, list):
        return [_namespace(item) for item in message]
    return message


def test_every_topic_type_is_tested() -> None:
    # The service events, which rosbags' store lacks, are checked against rclpy and the
    # std_srvs wheel in test_replay.py.
    assert set(MAKERS) == {topic.typename for topic in TOPICS.values()
                           if not topic.typename.endswith('_Event')}


@pytest.mark.parametrize('typename', sorted(MAKERS))
def test_any_message_with_the_fields_gives_rosbags_bytes(typename: str) -> None:
    rng = random.Random(typename)
    for _ in range(200):
        msg = MAKERS[typename](rng)
        expected = bytes(STORE.serialize_cdr(msg, typename))
        assert typestore.serialize(typename, msg) == expected
        assert typestore.serialize(typename, _namespace(msg)) == expected


@pytest.mark.parametrize('typename', sorted(set(MAKERS) - {'tf2_msgs/msg/TFMessage'}))
def test_rclpy_reads_what_we_write_and_we_write_what_rclpy_has(typename: str) -> None:
    serialization = pytest.importorskip('rclpy.serialization')
    cls = _rclpy_class(typename)
    rng = random.Random(typename)
    for _ in range(100):
        data = typestore.serialize(typename, MAKERS[typename](rng))
        back = serialization.deserialize_message(data, cls)
        # rclpy's message (array.array, bytes for `byte`) encodes to the same bytes, and
        # so does its plain copy, which pickles without the message package.
        assert typestore.serialize(typename, back) == data
        copied = pickle.dumps(typestore.plain(back))
        assert typename.split('/')[0].encode() not in copied
        assert typestore.serialize(typename, pickle.loads(copied)) == data


def test_rclpy_pads_where_we_do_not() -> None:
    serialization = pytest.importorskip('rclpy.serialization')
    sensor_msgs = pytest.importorskip('sensor_msgs.msg')
    # The case rclpy's own serializer pads wrongly: empty float64[] at the end.
    msg = sensor_msgs.JointState(name=['a'], position=[1.0])
    msg.header.stamp.sec = 3
    data = typestore.serialize('sensor_msgs/msg/JointState', msg)
    assert len(data) == 52 < len(serialization.serialize_message(msg))
    assert serialization.deserialize_message(data, sensor_msgs.JointState) == msg


@pytest.mark.parametrize('typename', sorted(MAKERS))
def test_schema_texts_give_the_type_hashes(typename: str) -> None:
    # The text, parsed again on its own, must describe the types the hash is of: then it
    # is complete, and a reader decodes with it what we encode.
    definition = typestore.definition(typename)
    assert definition.name == typename and definition.encoding == 'ros2msg'
    types = typesys.get_types_from_msg(definition.text, typename)
    store = typesys.get_typestore(typesys.Stores.EMPTY)
    store.register(types)
    assert store.hash_rihs01(typename) == definition.type_hash


@pytest.mark.parametrize('typename', sorted(set(MAKERS) - {'tf2_msgs/msg/TFMessage'}))
def test_hashes_and_dependencies_are_those_rosidl_installed(typename: str) -> None:
    # tf2_msgs has no wheel: its hash is checked above, from the text alone.
    path = _installed(typename, '.json')
    if path is None:
        pytest.skip(f'{typename} is not installed here')
    installed = json.loads(path.read_text(encoding='utf-8'))
    definition = typestore.definition(typename)
    assert definition.type_hash == installed['type_hashes'][0]['hash_string']
    # The schema holds each type it depends on once, after 80 '=' and MSG: pkg/Type.
    sections = definition.text.split('=' * 80 + '\n')[1:]
    named = [s.split('\n', 1)[0] for s in sections]
    referenced = [r['type_name'] for r in
                  installed['type_description_msg']['referenced_type_descriptions']]
    assert sorted(named) == sorted(f'MSG: {t.replace("/msg/", "/")}' for t in referenced)

"""
The message types of the logs, from rosbags' typestore of ROS 2 Jazzy.

rosbags ships the definitions of the standard message packages (tf2_msgs among them,
which has no wheel here) and serialises them to CDR, little endian, as rosbag2 does. From
it come, for each type, what an MCAP channel needs (:func:`definition`: the ``ros2msg``
schema text with the texts of its dependencies, and the RIHS01 type hash) and the
payloads (:func:`serialize`). So a recorder needs neither rclpy nor the ROS message
packages.

rclpy's ``serialize_message`` is not used: on the Jazzy wheels it leaves 4 or 8 bytes of
padding after a message whose last ``float64[]`` is empty, which rosbags' reader
rejects (docs/recording.md), and it would make every log need rclpy.
"""

from __future__ import annotations

import dataclasses
import functools
from types import SimpleNamespace
from typing import Any, cast, TYPE_CHECKING

import numpy as np

from pendimpact_ros.core.records import NS_PER_S

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

# numpy types of the primitive elements of arrays and sequences, of the size CDR gives
# them (rosbags writes an array's buffer as it is).
_DTYPES = {
    'bool': np.bool_, 'byte': np.uint8, 'char': np.uint8, 'int8': np.int8,
    'uint8': np.uint8, 'int16': np.int16, 'uint16': np.uint16, 'int32': np.int32,
    'uint32': np.uint32, 'int64': np.int64, 'uint64': np.uint64, 'float32': np.float32,
    'float64': np.float64,
}


@dataclasses.dataclass(frozen=True)
class MessageDefinition:
    """
    What an MCAP file needs to describe one message type.

    Attributes
    ----------
    name
        Full type name, ``pkg/msg/Type``: the schema name.
    encoding
        Schema encoding, ``'ros2msg'``.
    text
        The schema data: the type's definition, then each type it depends on, each
        introduced by a line of 80 ``=`` and ``MSG: pkg/Type``.
    type_hash
        ``RIHS01_<64 hex>``, the channel metadata ``topic_type_hash``.

    """

    name: str
    encoding: str
    text: str
    type_hash: str


#: The field rosidl gives an empty structure, which rclpy's classes do not show.
_EMPTY = 'structure_needs_at_least_one_member'
#: The services of the node (std_srvs), by type: the fields of request and response. rosbags'
#: store of Jazzy has service_msgs but no std_srvs. An empty request has the one byte
#: rosidl gives every empty structure.
_SERVICES = {
    'Trigger': (f'uint8 {_EMPTY}', 'bool success\nstring message'),
    'SetBool': ('bool data', 'bool success\nstring message'),
}


@functools.lru_cache(maxsize=None)
def store() -> Typestore:
    """Return the typestore of ROS 2 Jazzy with the node's service types (loaded once)."""
    from rosbags.typesys import get_typestore, Stores

    typestore = get_typestore(Stores.ROS2_JAZZY)
    typestore.register(_service_types())
    return typestore


def _service_types() -> dict[str, Any]:
    # Each service's request, response and the event rclpy's introspection publishes
    # (rosidl's <srv>_Event: the event's info and at most one request and one response),
    # named pkg/srv/Type as rosidl names them (rosbags' parser would say pkg/msg/Type).
    from rosbags.interfaces import Nodetype
    from rosbags.typesys import get_types_from_msg

    def named(name: str, text: str) -> dict[str, Any]:
        ((_, (consts, fields)),) = get_types_from_msg(text, name).items()
        return {name: (consts, fields)}

    found: dict[str, Any] = {}
    for srv, (request, response) in _SERVICES.items():
        name = f'std_srvs/srv/{srv}'
        found |= named(f'{name}_Request', request) | named(f'{name}_Response', response)
        info = (Nodetype.NAME, 'service_msgs/msg/ServiceEventInfo')
        found[f'{name}_Event'] = ([], [
            ('info', info),
            ('request', (Nodetype.SEQUENCE, ((Nodetype.NAME, f'{name}_Request'), 1))),
            ('response', (Nodetype.SEQUENCE, ((Nodetype.NAME, f'{name}_Response'), 1)))])
    return found


@functools.lru_cache(maxsize=None)
def definition(typename: str) -> MessageDefinition:
    """
    Return the schema text and type hash of ``typename`` (e.g. ``'tf2_msgs/msg/TFMessage'``).

    Raises
    ------
    rosbags.typesys.TypesysError
        If the type is not in the store.

    """
    text = (_service_event_text(typename) if typename.endswith('_Event')
            else store().generate_msgdef(typename, ros_version=2)[0])
    return MessageDefinition(name=typename, encoding='ros2msg', text=text,
                             type_hash=_rihs01(typename))


def _rihs01(typename: str) -> str:
    # rosbags hashes a `char` as a type of its own; rosidl reads it as uint8 (so
    # service_msgs/ServiceEventInfo's client_gid), and the hash must be rosidl's.
    from rosbags.interfaces import Nodetype

    def as_rosidl(desc: Any) -> Any:
        kind, arg = desc
        if kind == Nodetype.BASE and arg[0] == 'char':
            return (kind, ('uint8', arg[1]))
        if kind in (Nodetype.ARRAY, Nodetype.SEQUENCE):
            return (kind, (as_rosidl(arg[0]), arg[1]))
        return desc

    fielddefs = {name: (consts, [(field, as_rosidl(desc)) for field, desc in fields])
                 for name, (consts, fields) in store().fielddefs.items()}
    # hash_rihs01 reads nothing of the store but its fielddefs.
    fake: Any = SimpleNamespace(fielddefs=fielddefs)
    return str(type(store()).hash_rihs01(fake, typename))


def _service_event_text(typename: str) -> str:
    # rosbags writes msg types only. A service event: its fields, then a section for each
    # type it uses, every name in the pkg/Type form that readers of ros2msg resolve
    # (mcap-ros2-support refuses pkg/srv/Type in a field).
    rule = '=' * 80
    name = typename.removesuffix('_Event')
    sections = [_fields_text(typename)]
    for part in (f'{name}_Request', f'{name}_Response'):
        sections.append(f'{rule}\nMSG: {_short(part)}\n{_fields_text(part)}')
    info = store().generate_msgdef('service_msgs/msg/ServiceEventInfo', ros_version=2)[0]
    sections.append(f'{rule}\nMSG: service_msgs/ServiceEventInfo\n{info}')
    return '\n'.join(sections)


def _short(typename: str) -> str:
    package, _, name = typename.split('/')
    return f'{package}/{name}'


def _fields_text(typename: str) -> str:
    from rosbags.interfaces import Nodetype

    lines = []
    for field, desc in store().fielddefs[typename][1]:
        kind, arg = cast(Any, desc)
        if kind == Nodetype.BASE:
            lines.append(f'{arg[0]} {field}')
        elif kind == Nodetype.NAME:
            lines.append(f'{_short(arg)} {field}')
        else:
            (_, element), bound = arg
            lines.append(f'{_short(element)}[<={bound}] {field}')
    return '\n'.join(lines) + '\n'


def types() -> dict[str, Any]:
    """Return the store's message classes, by full type name."""
    return store().types


def stamp(t_ns: int) -> Any:
    """Return simulated time ``t_ns`` [ns] as a builtin_interfaces/msg/Time."""
    sec, nanosec = divmod(t_ns, NS_PER_S)
    return types()['builtin_interfaces/msg/Time'](sec=sec, nanosec=nanosec)


def header(frame: str, t_ns: int) -> Any:
    """Return a std_msgs/msg/Header of ``frame`` stamped ``t_ns`` [ns]."""
    return types()['std_msgs/msg/Header'](stamp=stamp(t_ns), frame_id=frame)


def encode(message: Any) -> bytes:
    """Return the CDR payload of a message of the store's own classes."""
    return bytes(store().serialize_cdr(message, message.__msgtype__, little_endian=True))


def serialize(typename: str, message: Any) -> bytes:
    """
    Return the CDR payload of ``message``, any object with the fields of ``typename``.

    The fields are read by their ROS names, so an rclpy message, a rosbags message and a
    :class:`types.SimpleNamespace` tree all do; sequences may be lists, arrays or numpy
    arrays, ``byte`` fields bytes of length 1 (as rclpy has them) or integers.

    Raises
    ------
    KeyError
        If ``typename`` is not in the store.
    AttributeError
        If ``message`` lacks a field of its type.

    """
    return encode(convert(typename, message))


def convert(typename: str, message: Any) -> Any:
    """Return ``message`` (fields read by name) as an instance of the store's class."""
    fields = store().fielddefs[typename][1]
    return store().types[typename](**{
        name: _value(desc, getattr(message, name, 0) if name == _EMPTY else
                     getattr(message, name)) for name, desc in fields})


def plain(message: Any) -> Any:
    """
    Return ``message`` as a tree of :class:`types.SimpleNamespace`, with the same fields.

    What :func:`serialize` takes, copied out of an rclpy (or rosbags) message: it pickles
    without the message packages and without rosbags, so the node hands its messages to
    the writer process, which encodes them, and loads neither. Sequences of messages
    become lists; every other value (numbers, strings, arrays) is kept as it is.
    """
    fields = getattr(type(message), 'get_fields_and_field_types', None)  # rclpy
    if fields is not None:
        names: Any = fields()
    elif dataclasses.is_dataclass(message):  # rosbags
        names = [f.name for f in dataclasses.fields(message)]
    elif isinstance(message, SimpleNamespace):
        names = list(vars(message))
    elif isinstance(message, (list, tuple)):
        return [plain(item) for item in message]
    else:
        return message
    return SimpleNamespace(**{name: plain(getattr(message, name)) for name in names})


def _value(desc: Any, value: Any) -> Any:
    from rosbags.interfaces import Nodetype

    kind, arg = desc
    if kind == Nodetype.BASE:
        return _scalar(arg[0], value)
    if kind == Nodetype.NAME:
        return convert(arg, value)
    (element_kind, element), _ = arg
    if element_kind == Nodetype.NAME:
        return [convert(element, item) for item in value]
    if element[0] == 'string':
        return [str(item) for item in value]
    return np.asarray(value, dtype=_DTYPES[element[0]])


def _scalar(kind: str, value: Any) -> Any:
    if kind == 'string':
        return str(value)
    if kind in ('float32', 'float64'):
        return float(value)
    if kind == 'bool':
        return bool(value)
    if isinstance(value, bytes):
        value = value[0]
    elif isinstance(value, str):
        value = ord(value)
    number = int(value)
    # rosbags packs `byte` as a signed char: the same bits for 128..255.
    return number - 256 if kind == 'byte' and number > 127 else number

"""
Message definitions for MCAP schemas: the ``ros2msg`` texts and RIHS01 type hashes.

rosbag2 stores, for every type, the type's ``.msg`` text followed by the text of each
type it depends on (depth first, each once, in sorted order per message), every one
introduced by a line of 80 ``=`` and ``MSG: pkg/Type``; readers (``rosbags``,
``mcap-ros2-support``, Rerun) parse it to decode the payloads. The channel metadata
carries the type hash. Both are data of the ROS message packages, so the package ships
them in ``ros2msg_schemas.json``, built by this module from the ``share/<pkg>/msg/``
files of installed message packages (the PyPI wheels or a ROS install), and a recorder
needs no ROS at all. Regenerate after a message package changes::

    python -m pendimpact_ros.recording.msgdefs --write     # or --check to compare only

There is no tf2_msgs wheel; its one-line ``TFMessage.msg`` and its hash (computed from
the type description, and checked in the tests with ``rosbags``) are written here.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import os
from pathlib import Path
import re
import sys
from typing import Iterable, Sequence

#: The types this package writes to MCAP logs.
TYPES = (
    'sensor_msgs/msg/JointState',
    'sensor_msgs/msg/Imu',
    'std_msgs/msg/Float64MultiArray',
    'std_msgs/msg/String',
    'rosgraph_msgs/msg/Clock',
    'diagnostic_msgs/msg/DiagnosticArray',
    'geometry_msgs/msg/WrenchStamped',
    'tf2_msgs/msg/TFMessage',
)

DATA_FILE = Path(__file__).with_name('ros2msg_schemas.json')

# tf2_msgs (ros2/geometry2, jazzy): not on PyPI.
_BUILTIN_TEXTS = {'tf2_msgs/TFMessage': 'geometry_msgs/TransformStamped[] transforms\n'}
_BUILTIN_HASHES = {
    'tf2_msgs/msg/TFMessage':
        'RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087',
}
_SEPARATOR = '=' * 80 + '\n'
# A field line starts with its type; rosbag2 finds dependencies with this same pattern.
_FIELD_TYPE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
_PRIMITIVES = frozenset((
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'))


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
        The schema data: the ``.msg`` text with the texts of its dependencies.
    type_hash
        ``RIHS01_<64 hex>``, the channel metadata ``topic_type_hash``.

    """

    name: str
    encoding: str
    text: str
    type_hash: str


@functools.lru_cache(maxsize=None)
def _load() -> dict[str, MessageDefinition]:
    entries = json.loads(DATA_FILE.read_text(encoding='utf-8'))
    return {name: MessageDefinition(name=name, encoding=entry['encoding'],
                                    text=entry['text'], type_hash=entry['hash'])
            for name, entry in entries.items()}


def definition(typename: str) -> MessageDefinition:
    """
    Return the shipped definition of ``typename`` (one of :data:`TYPES`).

    Raises
    ------
    KeyError
        If the type is not one this package writes.

    """
    return _load()[typename]


# -- building them from message packages ----------------------------------------------


def share_dirs() -> list[Path]:
    """Return where message packages may be: share/ of each AMENT_PREFIX_PATH entry, sys.prefix."""
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    prefixes.append(sys.prefix)
    return [Path(prefix) / 'share' for prefix in prefixes]


def _find(package: str, filename: str, dirs: Sequence[Path]) -> Path:
    for share in dirs:
        path = share / package / 'msg' / filename
        if path.is_file():
            return path
    raise FileNotFoundError(f'{package}/msg/{filename} is in none of '
                            + ', '.join(str(d) for d in dirs))


def _msg_text(name: str, dirs: Sequence[Path]) -> str:
    package, typ = name.split('/')[0], name.split('/')[-1]
    builtin = _BUILTIN_TEXTS.get(f'{package}/{typ}')
    if builtin is not None:
        return builtin
    return _find(package, f'{typ}.msg', dirs).read_text(encoding='utf-8')


def _dependencies(text: str, package: str) -> set[str]:
    found = set()
    for match in _FIELD_TYPE.finditer(text):
        typ = match.group(1)
        if typ not in _PRIMITIVES:
            # An unqualified type is of the same package, as in the .msg language.
            found.add(typ if '/' in typ else f'{package}/{typ}')
    return found


def full_text(typename: str, dirs: Sequence[Path] | None = None) -> str:
    """Return the rosbag2 schema text of ``typename`` built from message packages in ``dirs``."""
    search = share_dirs() if dirs is None else dirs
    seen: set[str] = set()

    def expand(name: str) -> str:
        text = _msg_text(name, search)
        out = text
        for dep in sorted(_dependencies(text, name.split('/')[0])):
            if dep not in seen:
                seen.add(dep)
                out += '\n' + _SEPARATOR + 'MSG: ' + dep + '\n' + expand(dep)
        return out

    return expand(typename)


def type_hash(typename: str, dirs: Sequence[Path] | None = None) -> str:
    """Return the RIHS01 hash of ``typename`` from its package's type description (.json)."""
    builtin = _BUILTIN_HASHES.get(typename)
    if builtin is not None:
        return builtin
    package, _, typ = typename.split('/')
    path = _find(package, f'{typ}.json', share_dirs() if dirs is None else dirs)
    return str(json.loads(path.read_text(encoding='utf-8'))['type_hashes'][0]['hash_string'])


def build(types: Iterable[str] = TYPES,
          dirs: Sequence[Path] | None = None) -> dict[str, dict[str, str]]:
    """Return the content of ``ros2msg_schemas.json`` built from message packages."""
    return {name: {'encoding': 'ros2msg', 'hash': type_hash(name, dirs),
                   'text': full_text(name, dirs)} for name in types}


def main(argv: Sequence[str] | None = None) -> int:
    """Write or check ``ros2msg_schemas.json`` against the installed message packages."""
    parser = argparse.ArgumentParser(prog='python -m pendimpact_ros.recording.msgdefs',
                                     description=main.__doc__)
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument('--write', action='store_true', help=f'(re)write {DATA_FILE.name}')
    group.add_argument('--check', action='store_true', help='compare only; exit 1 on change')
    args = parser.parse_args(argv)
    text = json.dumps(build(), indent=1, sort_keys=True) + '\n'
    if args.write:
        DATA_FILE.write_text(text, encoding='utf-8')
        print(f'wrote {DATA_FILE}')
        return 0
    same = DATA_FILE.is_file() and DATA_FILE.read_text(encoding='utf-8') == text
    print(f'{DATA_FILE.name}: ' + ('up to date' if same else 'differs from the packages'))
    return 0 if same else 1


if __name__ == '__main__':
    sys.exit(main())

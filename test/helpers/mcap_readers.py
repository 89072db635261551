"""
Readers we did not write, for the tests of the recorder, mcap-recover, review and the node.

Each reads a whole MCAP file and says what is in it, so that a test can compare what
independent readers see: rosbags' AnyReader, mcap's own reader with mcap-ros2-support,
and the ``rerun`` command line (``mcap check``, ``mcap convert``, ``rrd verify``).
"""

from __future__ import annotations

import collections
import dataclasses
import os
from pathlib import Path
import subprocess
from typing import Any

from helpers.installed import program

PROGRAMS = ('simulate', 'review', 'mcap-recover', 'sim')


def run_program(name: str, *args: str, timeout: float = 300.0) -> subprocess.CompletedProcess[str]:
    """Run an installed program with ``args``; Rerun's analytics off."""
    env = dict(os.environ, CI='1')
    return subprocess.run([str(program(name)), *args], capture_output=True, text=True,
                          timeout=timeout, check=False, env=env)


def rerun_binary() -> str:
    """Return the Rerun command-line binary itself (its Python wrapper outlives a kill)."""
    import rerun_cli

    return os.path.join(os.path.dirname(rerun_cli.__file__), 'rerun')


def rerun(*args: str, timeout: float = 120.0) -> subprocess.CompletedProcess[str]:
    """Run ``rerun ARGS`` with analytics off."""
    env = dict(os.environ, CI='1')
    return subprocess.run([rerun_binary(), *args], capture_output=True, text=True,
                          timeout=timeout, check=False, env=env)


#: Types that neither reader decodes: rosbags' store has no std_srvs (and its MCAP reader
#: renames pkg/srv/X_Event), mcap-ros2-support's parser refuses a `_` in a type name.
SERVICE_EVENT_TYPES = ('std_srvs/srv/',)


def decode_service_event(typename: str, data: bytes) -> Any:
    """Decode a service event with rclpy and the type support of the std_srvs wheel."""
    import importlib

    from rclpy.serialization import deserialize_message

    package, _, name = typename.split('/')
    service = getattr(importlib.import_module(f'{package}.srv'), name.removesuffix('_Event'))
    return deserialize_message(data, service.Event)


@dataclasses.dataclass
class Content:
    """
    What a reader saw: per topic the type, the times [ns] and the decoded messages.

    ``times`` are the simulated times the messages were logged at: their log times less
    ``log_time_offset``, which the file's ``pendimpact`` metadata record gives (read with
    mcap's reader; 0 in a file without it).
    """

    types: dict[str, str]
    times: dict[str, list[int]]
    messages: dict[str, list[Any]]
    qos: dict[str, Any]
    log_time_offset: int = 0

    def counts(self) -> dict[str, int]:
        """Return the number of messages per topic."""
        return {topic: len(times) for topic, times in self.times.items()}


def log_time_offset(path: Path) -> int:
    """Return the offset [ns] of the log times from simulated time that ``path`` records."""
    from mcap.reader import make_reader

    with open(path, 'rb') as stream:
        for record in make_reader(stream).iter_metadata():
            if record.name == 'pendimpact':
                return int(record.metadata.get('log_time_offset', '0'))
    return 0


def read_rosbags(path: Path) -> Content:
    """Read every message with rosbags' AnyReader (which checks the CDR sizes strictly)."""
    from rosbags.highlevel import AnyReader
    from rosbags.interfaces import ConnectionExtRosbag2

    types: dict[str, str] = {}
    times: dict[str, list[int]] = collections.defaultdict(list)
    messages: dict[str, list[Any]] = collections.defaultdict(list)
    qos: dict[str, Any] = {}
    with AnyReader([path]) as reader:
        for connection in reader.connections:
            types[connection.topic] = connection.msgtype
            assert isinstance(connection.ext, ConnectionExtRosbag2)    # an MCAP file
            qos[connection.topic] = connection.ext.offered_qos_profiles
        offset = log_time_offset(path)
        for connection, t_ns, raw in reader.messages():
            messages[connection.topic].append(
                decode_service_event(connection.msgtype, raw)
                if connection.msgtype.startswith(SERVICE_EVENT_TYPES)
                else reader.deserialize(raw, connection.msgtype))
            times[connection.topic].append(t_ns - offset)
    return Content(types, dict(times), dict(messages), qos, offset)


def read_mcap(path: Path) -> tuple[Content, dict[str, dict[str, str]], Any]:
    """Read every message with mcap + mcap-ros2-support; also the metadata and summary."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    types: dict[str, str] = {}
    times: dict[str, list[int]] = collections.defaultdict(list)
    messages: dict[str, list[Any]] = collections.defaultdict(list)
    qos: dict[str, Any] = {}
    offset = log_time_offset(path)
    with open(path, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        assert header.profile == 'ros2'
        factory = DecoderFactory()
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            assert schema is not None        # every channel of a ros2 profile has one
            if schema.name.startswith(SERVICE_EVENT_TYPES):
                decoded = decode_service_event(schema.name, message.data)
            else:
                decoder = factory.decoder_for(channel.message_encoding, schema)
                assert decoder is not None
                decoded = decoder(message.data)
            types[channel.topic] = schema.name
            qos[channel.topic] = channel.metadata['offered_qos_profiles']
            assert channel.message_encoding == 'cdr' and schema.encoding == 'ros2msg'
            assert channel.metadata['topic_type_hash'].startswith('RIHS01_')
            assert message.publish_time == message.log_time
            times[channel.topic].append(message.log_time - offset)
            messages[channel.topic].append(decoded)
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        summary = reader.get_summary()
    return Content(types, dict(times), dict(messages), qos, offset), metadata, summary


def check_with_rerun(path: Path, tmp: Path) -> None:
    """Assert that ``rerun mcap check`` finds no problem and a converted .rrd verifies."""
    done = rerun('mcap', 'check', str(path))
    # `rerun mcap check` exits 0 even when it reports a PROBLEM: read what it says.
    assert done.returncode == 0 and 'PROBLEM' not in done.stdout, done.stdout + done.stderr
    rrd = tmp / (path.stem + '.converted.rrd')
    done = rerun('mcap', 'convert', str(path), '-o', str(rrd), '--application-id', 'pendimpact')
    assert done.returncode == 0, done.stdout + done.stderr
    done = rerun('rrd', 'verify', str(rrd))
    assert done.returncode == 0, done.stdout + done.stderr
    # What the viewer shows when it opens the log: joint_states and impacts as plots.
    entities, _, _ = rrd_entities(rrd)
    plots = {path for path, fields in entities.items() if 'Scalars:scalars' in fields}
    assert any(p.endswith('/joint_states/position') for p in plots), sorted(plots)
    assert any(p.endswith('/impacts') for p in plots) or not any(
        p.endswith('/impacts') for p in entities), sorted(plots)
    # The URDF drawn in 3D, moved by /tf: Rerun's importer read robot_description (it
    # refused it while a link's visuals were not together) and /tf's frames.
    if any(p.endswith('/robot_description') for p in entities):
        bodies = [p for p, fields in entities.items()
                  if p.endswith('/visual_geometries/main_mass/body')]
        assert bodies and 'Boxes3D:half_sizes' in entities[bodies[0]], sorted(entities)
        assert any('Transform3D:child_frame' in fields for p, fields in entities.items()
                   if p.endswith('/tf')), sorted(entities)


def rrd_entities(path: Path) -> tuple[dict[str, set[str]], set[str], dict[str, int]]:
    """Return the recording's entities with their components, its timelines, rows per entity."""
    import rerun as rr

    reader = rr.chunk.RrdReader(str(path))
    entities: dict[str, set[str]] = {}
    timelines: set[str] = set()
    rows: dict[str, int] = collections.Counter()
    for chunk in reader.stream():
        fields = {f.name for f in chunk.to_record_batch().schema if ':' in f.name}
        entities.setdefault(chunk.entity_path, set()).update(fields)
        timelines.update(chunk.timeline_names)
        if not chunk.is_static:
            rows[chunk.entity_path] += chunk.num_rows
    return entities, timelines, dict(rows)


def rrd_column(path: Path, entity: str, component: str) -> tuple[list[int], list[Any]]:
    """Return the sim_time [ns] and the values of one component of one entity, in order."""
    import rerun as rr

    reader = rr.chunk.RrdReader(str(path))
    pairs: list[tuple[int, Any]] = []
    for chunk in reader.stream():
        if chunk.entity_path != entity or chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        names = batch.schema.names
        times = batch.column(names.index('sim_time')).cast('int64').to_pylist()
        values = batch.column(names.index(component)).to_pylist()
        pairs.extend(zip(times, values))
    pairs.sort(key=lambda p: p[0])
    return [t for t, _ in pairs], [v for _, v in pairs]

"""The MCAP recorder: files read back by readers we did not write, in rosbag2's layout."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
import random
import signal
import subprocess
import sys
import textwrap
import time
from types import SimpleNamespace

from helpers import mcap_readers
import numpy as np
from pendimpact_ros.core import records as R
from pendimpact_ros.core.errors import RecorderError
from pendimpact_ros.core.params import Params
from pendimpact_ros.core.records import ImpactEvent, Output
from pendimpact_ros.core.simulator import Simulator
from pendimpact_ros.core.topics import TOPICS
from pendimpact_ros.recording import typestore
from pendimpact_ros.recording.bulk_cdr import FixedLayout, StateEncoder
from pendimpact_ros.recording.mcap_log import McapLog
from pendimpact_ros.recording.recorder import log_time_offset, MessageFactory, Recorder
from pendimpact_ros.recording.tf import TransformBuilder
import pytest
from rosbags.typesys import get_typestore, Stores

STORE = get_typestore(Stores.ROS2_JAZZY)

RATE = 200.0
DURATION = 12.0
STATE_TOPICS = ('/joint_states', '/main_mass/accel', '/tf', '/clock')


def simulate(params: Params, duration: float = DURATION, rate: float = RATE) -> Output:
    """Return the core output of a run from rest."""
    return Simulator(params, sample_rate=rate).advance_to(duration)


@pytest.fixture(scope='module')
def single() -> tuple[Params, Output]:
    params = Params({'absorber.type': 'single'})
    output = simulate(params)
    assert len(output.impacts) > 0
    return params, output


def _stamp_ns(stamp: object) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)  # type: ignore[attr-defined]


@pytest.mark.parametrize('background', [False, True], ids=['in-process', 'writer-process'])
def test_log_reads_back_completely(tmp_path: Path, single: tuple[Params, Output],
                                   background: bool) -> None:
    params, output = single
    path = tmp_path / 'run.mcap'
    samples, impacts = output.samples, output.impacts
    before = time.time_ns()
    with Recorder(path, params, sample_rate=RATE, background=background) as recorder:
        # Handed over in pieces, as the node's ticks do.
        for a in range(0, len(samples), 137):
            part = slice(a, a + 137)
            within = (impacts.t >= samples.t[a]) & (
                impacts.t < (samples.t[a + 137] if a + 137 < len(samples) else np.inf))
            recorder.record_output(Output(type(samples)(samples.data[part]),
                                          type(impacts)(impacts.data[within])))
        recorder.record_message('excitation', SimpleNamespace(
            layout=SimpleNamespace(dim=[], data_offset=0), data=[0.4, 1.2]), 5.0)
        recorder.record_message('external_force', SimpleNamespace(
            header=SimpleNamespace(stamp=SimpleNamespace(sec=6, nanosec=0), frame_id=''),
            wrench=SimpleNamespace(force=SimpleNamespace(x=2.0, y=0.0, z=0.0),
                                   torque=SimpleNamespace(x=0.0, y=0.0, z=0.0))), 6.0)
    n = len(samples)
    expected = {'/joint_states': n, '/main_mass/accel': n, '/tf': n, '/clock': n,
                '/impacts': len(impacts), '/impacts/fields': 1, '/robot_description': 1,
                '/tf_static': 1, '/excitation': 1, '/external_force': 1}
    content = mcap_readers.read_rosbags(path)
    assert content.counts() == expected
    same, metadata, summary = mcap_readers.read_mcap(path)
    assert same.counts() == expected
    assert content.types == same.types == {
        '/joint_states': 'sensor_msgs/msg/JointState', '/main_mass/accel': 'sensor_msgs/msg/Imu',
        '/tf': 'tf2_msgs/msg/TFMessage', '/clock': 'rosgraph_msgs/msg/Clock',
        '/impacts': 'std_msgs/msg/Float64MultiArray', '/impacts/fields': 'std_msgs/msg/String',
        '/robot_description': 'std_msgs/msg/String', '/tf_static': 'tf2_msgs/msg/TFMessage',
        '/excitation': 'std_msgs/msg/Float64MultiArray',
        '/external_force': 'geometry_msgs/msg/WrenchStamped'}
    # Log time is the wall-clock time the recording began plus simulated time (the
    # default record.log_time), the same offset for both readers.
    assert before <= content.log_time_offset == same.log_time_offset <= time.time_ns()
    # Less that offset, log time is simulated time, on the sample grid, and so is every
    # header stamp.
    grid = [round(k * 1e9 / RATE) for k in range(n)]
    for topic in STATE_TOPICS:
        assert content.times[topic] == grid, topic
    assert [_stamp_ns(m.header.stamp) for m in content.messages['/joint_states']] == grid
    assert [_stamp_ns(m.clock) for m in content.messages['/clock']] == grid
    assert [_stamp_ns(m.transforms[0].header.stamp) for m in content.messages['/tf']] == grid
    assert content.times['/excitation'] == [5_000_000_000]
    assert list(content.messages['/excitation'][0].data) == [0.4, 1.2]
    assert content.messages['/external_force'][0].wrench.force.x == 2.0
    # The state itself.
    js = content.messages['/joint_states']
    assert [list(m.name) for m in js[:1]] == [['main_mass_joint', 'pendulum_joint']]
    np.testing.assert_array_equal([m.position for m in js], samples.data[:, [R.S_X, R.S_S]])
    np.testing.assert_array_equal([m.velocity for m in js], samples.data[:, [R.S_XD, R.S_SD]])
    np.testing.assert_array_equal([m.effort for m in js],
                                  samples.data[:, [R.S_FORCE, R.S_CONTACT]])
    np.testing.assert_array_equal(
        [m.linear_acceleration.x for m in content.messages['/main_mass/accel']], samples.xdd)
    # One impacts message per impact, at its own time, with the fields of the topic.
    assert content.times['/impacts'] == [round(t * 1e9) for t in impacts.t]
    np.testing.assert_array_equal([m.data for m in content.messages['/impacts']],
                                  [e.message_values() for e in impacts])
    fields = json.loads(content.messages['/impacts/fields'][0].data)
    assert [(f['name'], f['unit']) for f in fields] == list(ImpactEvent.FIELDS)
    # Each impacts message names its fields itself, in its one dimension's label.
    for message in content.messages['/impacts']:
        (dim,) = message.layout.dim
        assert dim.label.split(',') == [f['name'] for f in fields]
        assert dim.size == dim.stride == len(message.data)
    assert content.messages['/robot_description'][0].data.startswith('<?xml')
    # rosbag2's layout: QoS in the channel metadata, zstd chunks, statistics.
    # rosbags parses the QoS text as rosbag2 would.
    profile, = content.qos['/joint_states']
    assert (profile.reliability.name, profile.depth) == ('RELIABLE', 10)
    profile, = content.qos['/robot_description']
    assert profile.durability.name == 'TRANSIENT_LOCAL'
    assert 'durability: transient_local' in same.qos['/robot_description']
    assert summary.statistics.message_count == sum(expected.values())
    assert summary.chunk_indexes and all(c.compression == 'zstd' for c in summary.chunk_indexes)
    # The parameters of the run.
    record = metadata['pendimpact']
    assert json.loads(record['parameters']) == params.to_flat()
    assert json.loads(record['impact_fields']) == fields
    assert record['version'] and float(record['sample_rate']) == RATE
    assert int(record['log_time_offset']) == content.log_time_offset
    mcap_readers.check_with_rerun(path, tmp_path)


def test_log_time_can_be_simulated_time(tmp_path: Path, single: tuple[Params, Output]) -> None:
    params, output = single
    path = tmp_path / 'sim.mcap'
    with Recorder(path, params.with_overrides({'record.log_time': 'sim'}),
                  sample_rate=RATE) as recorder:
        recorder.record_output(output)
    content = mcap_readers.read_rosbags(path)
    assert content.log_time_offset == 0
    assert content.times['/joint_states'] == [round(t * 1e9) for t in output.samples.t]


def test_the_wall_clock_offset_counts_from_the_first_simulated_time() -> None:
    wall = 1_781_000_000_123_456_789
    params = Params()
    assert log_time_offset(params, start_time=2.5, wall_ns=wall) == wall - 2_500_000_000
    assert log_time_offset(params.with_overrides({'record.log_time': 'sim'}),
                           start_time=2.5, wall_ns=wall) == 0


def test_state_payloads_are_the_nodes_messages() -> None:
    # The bulk encoding must give exactly what the node publishes: its own message
    # builder's messages, serialized one by one.
    from pendimpact_ros.node import messages as ros_messages

    rng = np.random.default_rng(7)
    for kind in ('single', 'double', 'classical', 'none'):
        params = Params({'absorber.type': kind})
        factory = MessageFactory(params)
        rows = rng.normal(size=(50, R.NS)) * 1e3
        rows[:, R.S_T] = np.sort(rng.uniform(0.0, 1e5, size=50))
        t_ns = np.rint(rows[:, R.S_T] * 1e9).astype(np.int64)
        joints, accel, tf, clock = factory.state(rows, t_ns)
        state = ros_messages.StateMessages(kind)
        for i, row in enumerate(rows.tolist()):
            state.fill(row)
            assert joints[i] == typestore.serialize('sensor_msgs/msg/JointState',
                                                    state.joint_state), kind
            assert accel[i] == typestore.serialize('sensor_msgs/msg/Imu', state.imu), kind
            assert clock[i] == typestore.serialize(
                'rosgraph_msgs/msg/Clock', ros_messages.clock_message(row[R.S_T]))
        assert len(tf) == len(rows)
    # And an impact, labelled, is the node's impacts message too.
    params, output = Params({'absorber.type': 'double'}), simulate(Params(
        {'absorber.type': 'double'}), duration=20.0)
    for event in list(output.impacts)[:5]:
        assert MessageFactory(params).impact(event) == typestore.serialize(
            'std_msgs/msg/Float64MultiArray', ros_messages.impact_message(event))


def test_bulk_payloads_are_the_serializers() -> None:
    # Row by row, the fast path gives the bytes rosbags gives for the same message.
    rng = np.random.default_rng(11)
    for kind in ('single', 'classical', 'none'):
        encoder = StateEncoder(kind)
        rows = rng.normal(size=(40, R.NS)) * 1e2
        rows[:, R.S_T] = np.sort(rng.uniform(0.0, 1e4, size=40))
        t_ns = np.rint(rows[:, R.S_T] * 1e9).astype(np.int64)
        bulk = encoder.encode(rows, t_ns)
        for i, row in enumerate(rows):
            values = {str(c): float(row[c]) for c in range(R.NS)}
            t = int(t_ns[i])
            assert bulk[0][i] == encoder.joint_state_message(values, t), kind
            assert bulk[1][i] == encoder.accel_message(values, t), kind
            assert bulk[2][i] == encoder.clock_message(values, t), kind
        decoded = STORE.deserialize_cdr(bulk[0][0], 'sensor_msgs/msg/JointState')
        assert list(decoded.position) == [rows[0, R.S_X], rows[0, R.S_S]][:len(decoded.name)]


def test_fixed_layout_refuses_a_variable_payload() -> None:
    def variable(values: dict[str, float], t_ns: int) -> bytes:
        return b'x' * (1 + int(abs(values['a'])) % 3) + np.float64(values['a']).tobytes()

    with pytest.raises(RecorderError):
        FixedLayout(variable, ['a'])


def _compose(transforms: list[object]) -> dict[str, np.ndarray]:
    """Return each frame's origin in the world frame, composing parent -> child."""
    def rotate(q: tuple[float, ...], v: np.ndarray) -> np.ndarray:
        u, w = np.array(q[:3]), q[3]
        t = 2.0 * np.cross(u, v)
        return v + w * t + np.cross(u, t)

    def mul(a: tuple[float, ...], b: tuple[float, ...]) -> tuple[float, ...]:
        ax, ay, az, aw = a
        bx, by, bz, bw = b
        return (aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
                aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz)

    pose: dict[str, tuple[np.ndarray, tuple[float, ...]]] = {
        'world': (np.zeros(3), (0.0, 0.0, 0.0, 1.0))}
    pending = list(transforms)
    while pending:
        for tr in list(pending):
            parent = tr.header.frame_id  # type: ignore[attr-defined]
            if parent in pose:
                p, q = pose[parent]
                t, r = tr.transform.translation, tr.transform.rotation  # type: ignore
                pose[tr.child_frame_id] = (  # type: ignore[attr-defined]
                    p + rotate(q, np.array([t.x, t.y, t.z])), mul(q, (r.x, r.y, r.z, r.w)))
                pending.remove(tr)
    return {frame: p for frame, (p, _) in pose.items()}


@pytest.mark.parametrize('kind', ['single', 'double', 'classical'])
def test_tf_puts_the_links_where_the_model_has_them(kind: str) -> None:
    params = Params({'absorber.type': kind})
    builder = TransformBuilder(params)
    rng = random.Random(kind)
    rows = np.zeros((20, R.NS))
    rows[:, R.S_T] = np.arange(20) * 0.1
    rows[:, R.S_X] = [rng.uniform(-3, 3) for _ in range(20)]
    limit = 0.1 if kind == 'double' else 1.0 if kind == 'classical' else 0.8
    rows[:, R.S_S] = [rng.uniform(0 if kind == 'single' else -limit, limit) for _ in range(20)]
    payloads = builder.encode(rows, np.rint(rows[:, R.S_T] * 1e9).astype(np.int64))
    store = STORE
    static = builder.static_message(0)
    fixed = [] if static is None else store.deserialize_cdr(
        static, 'tf2_msgs/msg/TFMessage').transforms
    length = params.pendulum_length
    for row, payload in zip(rows, payloads):
        moving = store.deserialize_cdr(payload, 'tf2_msgs/msg/TFMessage').transforms
        where = _compose(list(moving) + list(fixed))
        x, s = row[R.S_X], row[R.S_S]
        np.testing.assert_allclose(where['main_mass'], [x, 0.0, 0.0], atol=1e-12)
        if kind == 'classical':
            # The ball's centre rides at z = its radius above the main mass's origin.
            assert where['ball'][0] == pytest.approx(x + s, abs=1e-12)
        else:
            np.testing.assert_allclose(
                where['bob'], [x + length * math.sin(s), 0.0, -length * math.cos(s)],
                atol=1e-9)


def test_refuses_to_overwrite_and_closes_once(tmp_path: Path) -> None:
    params = Params()
    path = tmp_path / 'run.mcap'
    path.write_bytes(b'precious')
    for background in (False, True):
        with pytest.raises(RecorderError, match='refusing to overwrite'):
            Recorder(path, params, background=background)
        assert path.read_bytes() == b'precious'
    recorder = Recorder(path, params, overwrite=True)
    recorder.record_output(simulate(params, 1.0))
    recorder.close()
    recorder.close()
    assert recorder.closed
    recorder.record_output(simulate(params, 1.0))  # ignored once closed
    assert mcap_readers.read_rosbags(path).counts()['/joint_states'] == int(RATE) + 1
    log = McapLog(tmp_path / 'other.mcap')
    log.close()
    log.close()


def test_cannot_create_in_a_missing_folder(tmp_path: Path) -> None:
    with pytest.raises(RecorderError, match='cannot create'):
        Recorder(tmp_path / 'missing' / 'run.mcap', Params())


def test_topics_have_the_nodes_qos() -> None:
    from pendimpact_ros.node import qos
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy

    # Every topic of the log is the node's (/tf and /tf_static where tf2_msgs is there),
    # but the times a replay advances to.
    assert set(qos.PROFILES) == set(TOPICS) - {'replay/advance_times'}
    # /tf and /tf_static as tf2's broadcasters offer them.
    assert (qos.TF.depth, qos.TF.durability) == (100, DurabilityPolicy.VOLATILE)
    assert (qos.TF_STATIC.depth, qos.TF_STATIC.durability) == (
        1, DurabilityPolicy.TRANSIENT_LOCAL)
    for name, profile in qos.PROFILES.items():
        topic = TOPICS[name]
        assert profile.history == HistoryPolicy.KEEP_LAST, name
        assert profile.reliability == ReliabilityPolicy.RELIABLE, name
        assert profile.depth == topic.depth, name
        assert (profile.durability == DurabilityPolicy.TRANSIENT_LOCAL) == topic.latched, name


def test_no_clock_when_the_node_publishes_none(tmp_path: Path) -> None:
    params = Params({'sim.publish_clock': False})
    path = tmp_path / 'run.mcap'
    with Recorder(path, params) as recorder:
        recorder.record_output(simulate(params, 1.0))
    counts = mcap_readers.read_rosbags(path).counts()
    assert '/clock' not in counts and counts['/joint_states'] == counts['/tf'] == RATE + 1


def test_parameter_changes_are_noted(tmp_path: Path) -> None:
    params = Params()
    path = tmp_path / 'run.mcap'
    changed = params.with_overrides({'excitation.frequency': 1.2})
    with Recorder(path, params) as recorder:
        recorder.record_output(simulate(params, 1.0))
        recorder.record_parameters(changed, 1.0)
    _, metadata, _ = mcap_readers.read_mcap(path)
    note = metadata['pendimpact.parameters']
    assert float(note['t']) == 1.0
    assert json.loads(note['parameters'])['excitation.frequency'] == 1.2


def test_a_parameter_change_seen_without_samples_is_noted_with_the_next(tmp_path: Path) -> None:
    # A node tick can give an output with no samples (advanced to the time it is at)
    # right after a parameter set: the change must wait for the next samples.
    params = Params()
    changed = params.with_overrides({'excitation.frequency': 1.2})
    sim = Simulator(params, sample_rate=RATE)
    path = tmp_path / 'run.mcap'
    with Recorder(path, params) as recorder:
        recorder.on_output(sim.advance_to(1.0), params, 0)
        sim.set_params(changed)
        empty = sim.advance_to(1.0)
        assert len(empty.samples) == 0
        recorder.on_output(empty, changed, 0)
        later = sim.advance_to(2.0)
        recorder.on_output(later, changed, 0)
    _, metadata, _ = mcap_readers.read_mcap(path)
    note = metadata['pendimpact.parameters']
    assert float(note['t']) == later.samples.t[0]
    assert json.loads(note['parameters'])['excitation.frequency'] == 1.2


# Records samples and a command with ROS and numba unimportable: recording/ needs neither
# (in this process; a background writer is a process of its own, not watched), and with a
# background writer this process needs no rosbags either.
WITHOUT_ROS = textwrap.dedent("""
    import importlib.abc, sys
    BLOCKED = {'rclpy', 'numba', 'std_msgs', 'sensor_msgs', 'geometry_msgs', 'tf2_msgs',
               'builtin_interfaces', 'rosgraph_msgs', 'diagnostic_msgs'}
    if sys.argv[2] == 'background':
        BLOCKED.add('rosbags')  # the writer process encodes: the node's needs no rosbags
    class Block(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            if name.split('.')[0] in BLOCKED:
                raise ImportError(name + ' is blocked')
    sys.meta_path.insert(0, Block())
    from types import SimpleNamespace as NS
    import numpy as np
    from pendimpact_ros.core import records as R
    from pendimpact_ros.core.params import Params
    from pendimpact_ros.recording.recorder import Recorder
    rows = np.zeros((100, R.NS))
    rows[:, R.S_T] = np.arange(100) / 100.0
    rows[:, R.S_X] = np.sin(rows[:, R.S_T])
    output = R.Output(R.Samples(rows), R.ImpactEvents.empty())
    with Recorder(sys.argv[1], Params({'absorber.type': 'double'}), sample_rate=100.0,
                  background=sys.argv[2] == 'background') as recorder:
        recorder.record_output(output)
        recorder.record_message('excitation', NS(layout=NS(dim=[], data_offset=0),
                                                 data=[0.3, 1.1]), 0.5)
    # An optional import fails quietly: being blocked is not enough, none may be loaded.
    loaded = BLOCKED & {name.split('.')[0] for name in sys.modules}
    sys.exit(f'loaded: {sorted(loaded)}' if loaded else 0)
""")


@pytest.mark.parametrize('background', [False, True], ids=['in-process', 'writer-process'])
def test_records_without_ros_or_numba(tmp_path: Path, background: bool) -> None:
    path = tmp_path / 'run.mcap'
    done = subprocess.run([sys.executable, '-P', '-c', WITHOUT_ROS, str(path),
                           'background' if background else 'here'],
                          capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == 0, done.stderr
    content = mcap_readers.read_rosbags(path)
    assert content.counts()['/joint_states'] == 100
    assert list(content.messages['/excitation'][0].data) == [0.3, 1.1]


WRITER = textwrap.dedent("""
    import os, signal, sys, time
    from pendimpact_ros.core.params import Params
    from pendimpact_ros.recording.recorder import Recorder
    from pendimpact_ros.core.simulator import Simulator
    sim = Simulator(Params(), sample_rate=1000.0)
    recorder = Recorder(sys.argv[1], Params(), sample_rate=1000.0, background=True)
    print(recorder.worker_pid, flush=True)
    t = 0.0
    for _ in range(40):
        t += 0.05
        recorder.record_output(sim.advance_to(t))
        time.sleep(0.02)
    os.kill(os.getpid(), signal.SIGKILL)
""")


def test_writer_process_finishes_the_file_when_the_node_is_killed(tmp_path: Path) -> None:
    path = tmp_path / 'run.mcap'
    done = subprocess.run([sys.executable, '-c', WRITER, str(path)], capture_output=True,
                          text=True, timeout=120, check=False)
    assert done.returncode == -signal.SIGKILL, done.stderr
    worker = int(done.stdout.split()[0])
    deadline = time.monotonic() + 30.0
    while _alive(worker) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not _alive(worker)
    counts = mcap_readers.read_rosbags(path).counts()
    # Everything handed over before the kill is in the file, which is complete.
    assert counts['/joint_states'] >= 1000, counts


def _alive(pid: int) -> bool:
    try:
        with open(f'/proc/{pid}/stat', encoding='utf-8') as stat:
            return stat.read().split(') ')[-1][0] != 'Z'
    except FileNotFoundError:
        return False


def test_background_recorder_reports_a_dead_writer(tmp_path: Path) -> None:
    params = Params()
    recorder = Recorder(tmp_path / 'run.mcap', params, background=True)
    pid = recorder.worker_pid
    assert pid is not None and pid != os.getpid()
    os.kill(pid, signal.SIGKILL)
    time.sleep(0.2)
    output = simulate(params, 1.0)
    with pytest.raises(RecorderError, match='recorder process'):
        for _ in range(100):
            recorder.record_output(output)
            recorder.flush()
    recorder.close()

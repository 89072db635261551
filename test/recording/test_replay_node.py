"""
``replay`` on a log the installed ``sim`` wrote over DDS, and on that log edited or cut.

One node run (a process of its own, a private domain) gets excitation changes with and
without a phase, external forces that its watchdog ends, a parameter set, a pause with
steps, and a reset, each over DDS; then it is stopped and its log replayed. The log is
also rewritten with mcap's writer (one sample moved, the restitution it claims changed)
and cut short, and read with readers we did not write for its service events.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
import re
import shutil
import signal
import subprocess
from typing import Any, Callable

from helpers import mcap_readers
import pytest

rclpy = pytest.importorskip('rclpy')

RATE = 100.0
NAMESPACE = f'/replay_{os.getpid()}'
NODE = f'{NAMESPACE}/pendimpact_sim'
# A fast pendulum started off its stop: impacts from the first second on.
ROS_ARGS = ('-p', f'sim.publish_rate:={RATE}', '-p', 'absorber.pendulum_frequency:=5.0',
            '-p', 'initial.state:=[0.0, 0.0, 0.1, 0.0]')


def _drive(log_path: Path) -> dict[str, list[Any]]:
    """Run the node, command it over DDS, stop it; return the service events seen."""
    from geometry_msgs.msg import WrenchStamped
    from helpers.node_process import double, Observer, start_sim
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64MultiArray
    from std_srvs.srv import SetBool, Trigger

    node = start_sim(log_path.with_suffix('.txt'), NAMESPACE, *ROS_ARGS,
                     '-p', f'record.path:={log_path}')
    observer = Observer(NAMESPACE)
    try:
        clock = observer.record(Clock, '/clock')
        events = {name: observer.record(srv.Event, f'pendimpact_sim/{name}/_service_event')
                  for name, srv in (('reset', Trigger), ('pause', SetBool))}
        excitation = observer.node.create_publisher(Float64MultiArray, 'excitation', 10)
        force = observer.node.create_publisher(WrenchStamped, 'external_force', 10)

        def now() -> float:
            return clock[-1][1].clock.sec + clock[-1][1].clock.nanosec * 1e-9 if clock else 0.0

        def until(t: float) -> None:
            observer.spin_until(lambda: now() >= t, timeout=120.0)

        observer.spin_until(lambda: excitation.get_subscription_count() > 0
                            and force.get_subscription_count() > 0, timeout=120.0)
        until(0.3)
        excitation.publish(Float64MultiArray(data=[0.8, 1.2]))
        push = WrenchStamped()
        push.wrench.force.x = 3.0           # held external_force.timeout = 0.5 s
        force.publish(push)
        until(0.9)
        excitation.publish(Float64MultiArray(data=[0.4, 1.6, 1.0]))   # switch at a phase
        assert observer.set_parameter('absorber.restitution', double(0.4)).successful
        until(1.4)
        assert observer.call(SetBool, 'pendimpact_sim/pause', SetBool.Request(data=True))
        for _ in range(3):
            assert observer.call(Trigger, 'pendimpact_sim/step', Trigger.Request()).success
        push.wrench.force.x = -2.0
        force.publish(push)
        observer.spin_for(0.3)
        assert observer.call(SetBool, 'pendimpact_sim/pause', SetBool.Request(data=False))
        until(now() + 0.4)
        assert observer.call(Trigger, 'pendimpact_sim/reset', Trigger.Request()).success
        until(now() + 0.8)
        observer.spin_until(lambda: len(events['reset']) >= 2 and len(events['pause']) >= 4,
                            timeout=30.0)
        return {name: [msg for _, msg in seen] for name, seen in events.items()}
    finally:
        observer.close()
        node.send_signal(signal.SIGINT)
        node.wait(60)


@pytest.fixture(scope='module')
def run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, list[Any]]]:
    log = tmp_path_factory.mktemp('replay') / 'run.mcap'
    events = _drive(log)
    assert log.exists(), log.with_suffix('.txt').read_text()
    return log, events


def _replay(log: Path, *args: str) -> subprocess.CompletedProcess[str]:
    return mcap_readers.run_program('replay', str(log), *args)


def _largest(stdout: str) -> list[float]:
    return [float(v) for v in re.findall(r'(?:position|velocity|effort) (\S+)', stdout)]


def test_the_log_is_what_the_model_produces(run: tuple[Path, Any]) -> None:
    log, _ = run
    done = _replay(log, '--tolerance', '0')
    assert done.returncode == 0, (done.stdout, done.stderr)
    assert 'the log is what the model produces' in done.stdout
    largest = _largest(done.stdout)
    assert len(largest) == 6 and max(largest) == 0.0, done.stdout
    samples = int(re.search(r'(\d+) samples', done.stdout).group(1))  # type: ignore
    impacts = int(re.search(r'(\d+) impacts compared', done.stdout).group(1))  # type: ignore
    assert samples > 2.5 * RATE and impacts > 0, done.stdout


def test_the_log_holds_every_call_as_rosbag2_records_service_events(
        run: tuple[Path, dict[str, list[Any]]]) -> None:
    from helpers.node_process import stamp_ns

    log, seen = run
    content = mcap_readers.read_rosbags(log)
    reset = f'{NODE}/reset/_service_event'
    assert content.types[reset] == 'std_srvs/srv/Trigger_Event'
    assert content.types[f'{NODE}/pause/_service_event'] == 'std_srvs/srv/SetBool_Event'
    kinds = [(m.info.event_type, len(m.request), len(m.response))
             for m in content.messages[reset]]
    # Received (with the request), then sent (with the response): 1 and 2.
    assert kinds == [(1, 1, 0), (2, 0, 1)], kinds
    assert content.messages[reset][1].response[0].success
    pauses = [m.request[0].data for m in content.messages[f'{NODE}/pause/_service_event']
              if m.info.event_type == 1]
    assert pauses == [True, False]
    steps = content.messages[f'{NODE}/step/_service_event']
    assert [m.info.sequence_number for m in steps] == [1, 1, 2, 2, 3, 3]
    # The log's stamps are simulated time, as everything in it; its log time too.
    assert [stamp_ns(m.info.stamp) for m in content.messages[reset]] == \
        content.times[reset]
    # What rclpy's introspection published over DDS: the same calls, with contents.
    assert [(m.info.event_type, len(m.request), len(m.response)) for m in seen['reset']] \
        == kinds
    assert [m.request[0].data for m in seen['pause'] if m.info.event_type == 1] == pauses
    # mcap's own reader decodes the schemas the file carries.
    messages = mcap_readers.read_mcap(log)[0]
    assert messages.types[reset] == 'std_srvs/srv/Trigger_Event'
    assert len(messages.messages[reset]) == 2


def _rewrite(src: Path, dst: Path, *, message: Callable[[str, int, bytes], bytes] | None = None,
             metadata: Callable[[str, dict[str, str]], dict[str, str]] | None = None) -> None:
    """Copy a log with mcap's reader and writer, changing messages or metadata on the way."""
    from mcap.reader import make_reader
    from mcap.writer import CompressionType, Writer

    with open(src, 'rb') as fin, open(dst, 'wb') as fout:
        reader = make_reader(fin)
        summary = reader.get_summary()
        assert summary is not None
        header = reader.get_header()
        writer = Writer(fout, compression=CompressionType.ZSTD)
        writer.start(profile=header.profile, library=header.library)
        schemas = {sid: writer.register_schema(s.name, s.encoding, s.data)
                   for sid, s in summary.schemas.items()}
        channels = {cid: writer.register_channel(c.topic, c.message_encoding,
                                                 schemas[c.schema_id], c.metadata)
                    for cid, c in summary.channels.items()}
        for record in reader.iter_metadata():
            values = dict(record.metadata)
            writer.add_metadata(record.name, metadata(record.name, values) if metadata
                                else values)
        for _, channel, msg in reader.iter_messages(log_time_order=False):
            data = message(channel.topic, msg.log_time, msg.data) if message else msg.data
            writer.add_message(channels[channel.id], msg.log_time, data, msg.publish_time,
                               msg.sequence)
        writer.finish()  # type: ignore[no-untyped-call]


def test_a_sample_edited_by_hand_is_caught_at_its_time(
        run: tuple[Path, Any], tmp_path: Path) -> None:
    from rosbags.typesys import get_typestore, Stores

    log, _ = run
    store = get_typestore(Stores.ROS2_JAZZY)
    content = mcap_readers.read_rosbags(log)
    times = content.times[f'{NAMESPACE}/joint_states']
    edited_at = times[len(times) // 2]          # simulated time [ns]

    def nudge(topic: str, t_ns: int, data: bytes) -> bytes:
        # t_ns is the log time: simulated time plus the log's offset (record.log_time).
        if topic != f'{NAMESPACE}/joint_states' or t_ns != edited_at + content.log_time_offset:
            return data
        msg = store.deserialize_cdr(data, 'sensor_msgs/msg/JointState')
        msg.position = msg.position.copy()
        msg.position[1] += 1e-6
        return bytes(store.serialize_cdr(msg, 'sensor_msgs/msg/JointState'))

    edited = tmp_path / 'edited.mcap'
    _rewrite(log, edited, message=nudge)
    done = _replay(edited)
    assert done.returncode == 1, (done.stdout, done.stderr)
    assert f'part at t = {edited_at / 1e9:.9g} s' in done.stdout, done.stdout
    assert 'position' in done.stdout.splitlines()[-1]
    assert max(_largest(done.stdout)) == pytest.approx(1e-6, rel=1e-6)
    # The same file, rewritten without the edit, is still the model's.
    copy = tmp_path / 'copy.mcap'
    _rewrite(log, copy)
    assert _replay(copy).returncode == 0


def test_a_log_claiming_another_restitution_is_caught(run: tuple[Path, Any],
                                                      tmp_path: Path) -> None:
    log, _ = run

    def other(name: str, values: dict[str, str]) -> dict[str, str]:
        if name == 'pendimpact':
            params = json.loads(values['parameters'])
            assert params['absorber.restitution'] == 0.6
            values['parameters'] = json.dumps({**params, 'absorber.restitution': 0.7})
        return values

    claimed = tmp_path / 'claimed.mcap'
    _rewrite(log, claimed, metadata=other)
    done = _replay(claimed)
    assert done.returncode == 1, (done.stdout, done.stderr)
    t_part = float(re.search(r'part at t = (\S+) s', done.stdout).group(1))  # type: ignore
    # Not before the first impact, which is where the restitution first acts.
    first_impact = mcap_readers.read_rosbags(log).messages[f'{NAMESPACE}/impacts'][0].data[0]
    assert t_part >= first_impact - 1.5 / RATE, done.stdout


def test_a_log_cut_short_replays_up_to_its_end(run: tuple[Path, Any],
                                               tmp_path: Path) -> None:
    log, _ = run
    whole = log.read_bytes()
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(whole[:int(len(whole) * 0.6)])
    done = _replay(cut, '--tolerance', '0')
    assert done.returncode == 0, (done.stdout, done.stderr)
    assert 'cut short' in done.stdout
    samples = int(re.search(r'(\d+) samples', done.stdout).group(1))  # type: ignore
    full = int(re.search(r'(\d+) samples', _replay(log).stdout).group(1))  # type: ignore
    assert 0 < samples < full
    # And what mcap-recover makes of it.
    fixed = tmp_path / 'fixed.mcap'
    assert mcap_readers.run_program('mcap-recover', str(cut), str(fixed)).returncode == 0
    done = _replay(fixed, '--tolerance', '0')
    assert done.returncode == 0 and 'cut short' not in done.stdout, done.stdout
    assert int(re.search(r'(\d+) samples', done.stdout).group(1)) == samples  # type: ignore


def test_bad_input_is_one_line_and_exit_2(tmp_path: Path) -> None:
    junk = tmp_path / 'junk.mcap'
    junk.write_bytes(b'not an mcap file at all')
    for path in (junk, tmp_path / 'missing.mcap'):
        done = _replay(path)
        assert done.returncode == 2, (done.stdout, done.stderr)
        assert done.stdout == '' and len(done.stderr.strip().splitlines()) == 1, done.stderr
    shutil.copy(junk, tmp_path / 'copy.mcap')

"""
The installed ``sim`` with its sinks' children under faults, observed over DDS.

A recorder frozen with SIGSTOP for seconds must not hold up joint_states or simulated
time, must show in /diagnostics as behind while it is, and must catch up after SIGCONT
with every sample in its file. A node killed with SIGKILL leaves one ERROR line per
child in its log (no traceback) and complete files.
"""

from __future__ import annotations

import os
from pathlib import Path
import signal
import time
from typing import Any, Iterator

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from helpers import mcap_readers
from helpers.node_process import NODE, Observer, stamp_ns, start_sim
from helpers.processes import children, wait_gone
import numpy as np
import pytest
from sensor_msgs.msg import JointState

pytestmark = pytest.mark.faults

RATE = 500.0
PERIOD_NS = round(1e9 / RATE)
# Long enough to fill the queue to the child with seconds of data at RATE.
FROZEN = 3.5


class Rig:
    """A sim process with sinks, and its observer."""

    def __init__(self, tmp_path: Path, name: str, *ros_args: str) -> None:
        self.namespace = f'/sink_{name}_{os.getpid()}'
        self.log = tmp_path / 'sim.log'
        self.process = start_sim(self.log, self.namespace, *ros_args)
        self.observer = Observer(self.namespace)
        self.joints = self.observer.record(JointState, 'joint_states', depth=5000)
        self.diagnostics = self.observer.record(DiagnosticArray, '/diagnostics')
        # The first start after a build compiles the engine (numba caches it after).
        self.observer.spin_until(
            lambda: len(self.joints) > 100 or self.process.poll() is not None, timeout=120.0)
        assert self.process.poll() is None, self.output()

    def output(self) -> str:
        return self.log.read_text(errors='replace')

    def sink_statuses(self, name: str) -> list[tuple[int, Any]]:
        fqn = f'{self.namespace}/{NODE}'
        return [(t, s) for t, m in self.diagnostics for s in m.status
                if s.name == f'{fqn}: {name}']

    def close(self) -> None:
        if self.process.poll() is None:
            self.process.kill()
            self.process.wait()
        self.observer.close()


@pytest.fixture
def recording(tmp_path: Path) -> Iterator[Rig]:
    rig = Rig(tmp_path, 'frozen', '-p', f'record.path:={tmp_path / "run.mcap"}',
              '-p', f'sim.publish_rate:={RATE}')
    try:
        yield rig
    finally:
        rig.close()


def _values(status: Any) -> dict[str, str]:
    return {v.key: v.value for v in status.values}


def test_a_frozen_recorder_never_holds_up_the_node(recording: Rig, tmp_path: Path) -> None:
    rig = recording
    # Keeping up, as /diagnostics says once a second.
    rig.observer.spin_until(lambda: bool(rig.sink_statuses('recorder')), timeout=5.0)
    _, status = rig.sink_statuses('recorder')[-1]
    assert status.level == DiagnosticStatus.OK and status.message == 'keeping up', status
    assert status.hardware_id == f'{rig.namespace}/{NODE}/recorder'
    values = _values(status)
    assert values['alive'] == 'true' and values['dropped_batches'] == '0', values
    assert float(values['behind_s']) < 1.0, values
    (writer,) = children(rig.process.pid)
    os.kill(writer, signal.SIGSTOP)
    try:
        frozen_at = time.monotonic_ns()
        rig.observer.spin_for(FROZEN)
        resumed_at = time.monotonic_ns()
    finally:
        os.kill(writer, signal.SIGCONT)
    # Caught up: a recorder status after the resume says so.
    rig.observer.spin_until(lambda: any(
        t > resumed_at + 1e9 and s.level == DiagnosticStatus.OK
        for t, s in rig.sink_statuses('recorder')), timeout=10.0)
    rig.process.send_signal(signal.SIGINT)
    assert rig.process.wait(60) == 0, rig.output()
    received = np.array([t for t, _ in rig.joints])
    stamps = np.array([stamp_ns(m.header.stamp) for _, m in rig.joints])
    during = (received >= frozen_at) & (received <= resumed_at)
    # joint_states kept coming at the rate, sample after sample, in simulated real time.
    gaps = np.diff(received[(received >= frozen_at - 1e8) & (received <= resumed_at + 1e8)])
    print(f'largest gap of joint_states while the recorder was frozen: {gaps.max() / 1e6:.1f} ms')
    assert gaps.max() < 0.25 * FROZEN * 1e9, f'largest gap {gaps.max() / 1e6:.0f} ms'
    assert np.count_nonzero(during) >= 0.8 * FROZEN * RATE
    assert np.all(np.diff(stamps) == PERIOD_NS)
    span = (stamps[during][-1] - stamps[during][0]) / (received[during][-1] - received[during][0])
    assert span == pytest.approx(1.0, abs=0.1)
    # While frozen, /diagnostics said the recorder was behind, and by how much.
    behind = [s for t, s in rig.sink_statuses('recorder') if frozen_at + 1.8e9 < t < resumed_at]
    assert behind and all(s.level == DiagnosticStatus.WARN for s in behind), behind
    assert float(_values(behind[-1])['behind_s']) > 1.0, _values(behind[-1])
    assert _values(behind[-1])['alive'] == 'true'
    output = rig.output()
    assert 'behind real time' not in output and 'ERROR' not in output, output
    # Every sample published is in the log, none twice, none missing.
    content = mcap_readers.read_rosbags(tmp_path / 'run.mcap')
    logged = np.array(content.times[f'{rig.namespace}/joint_states'])
    assert np.all(np.diff(logged) == PERIOD_NS)
    assert logged[0] <= stamps[0] and logged[-1] >= stamps[-1]


def test_a_killed_node_leaves_one_line_per_child_and_complete_files(tmp_path: Path) -> None:
    log, views = tmp_path / 'run.mcap', tmp_path / 'run.rrd'
    rig = Rig(tmp_path, 'killed', '-p', f'record.path:={log}', '-p', 'rerun.mode:=save',
              '-p', f'rerun.path:={views}')
    try:
        sinks = children(rig.process.pid)
        assert len(sinks) == 2, sinks
        rig.process.send_signal(signal.SIGKILL)
        rig.process.wait(30)
        wait_gone(sinks, timeout=30.0)
    finally:
        rig.close()
    lines = rig.output().splitlines()
    errors = [line for line in lines if line.startswith('[ERROR]')]
    assert len(errors) == 2, lines
    assert all('the node ended without closing it (was it killed?)' in e for e in errors)
    assert any(f'finished {log}: it is complete' in e for e in errors), errors
    assert not any('Traceback' in line or 'Error:' in line for line in lines), lines
    content = mcap_readers.read_rosbags(log)
    # What the node had handed over before it died (it hands over every 50 ms).
    assert len(content.times[f'{rig.namespace}/joint_states']) >= 90
    verified = mcap_readers.rerun('rrd', 'verify', str(views))
    assert verified.returncode == 0, verified.stdout + verified.stderr
    assert mcap_readers.rrd_entities(views)[2]['/structure/x'] >= 90

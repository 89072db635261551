"""
The installed ``sim`` started free-running (real-time factor 0), as a real process.

It runs faster than real time and still answers its services; at a real-time factor
set while it runs, a frequency command keeps the force continuous and changes the
response exactly as the offline engine says it should; SIGTERM ends it with exit
code 0. The helpers are those of test_node_process.py; this module has a domain and a
namespace of its own.
"""

from __future__ import annotations

import math
import os
import random
import signal
import subprocess
from typing import Any, Iterator

from diagnostic_msgs.msg import DiagnosticArray
from helpers.installed import installed
from helpers.node_process import double, NODE, Observer, stamp_ns, start_sim
import numpy as np
from pendimpact_ros.core.params import load
from pendimpact_ros.core.simulator import Simulator
import pytest
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

DOMAIN = random.SystemRandom().randrange(1, 102)
NAMESPACE = f'/test_node_freerun_{os.getpid()}'
RATE = 100.0


class Rig:
    """The free-running sim process and its observer."""

    def __init__(self, observer: Observer, process: subprocess.Popen[bytes]) -> None:
        self.observer = observer
        self.process = process
        self.clock = observer.record(Clock, '/clock')
        self.diagnostics = observer.record(DiagnosticArray, '/diagnostics')

    def measured(self) -> float:
        """Return the real-time factor in the node's latest diagnostics."""
        self.observer.spin_until(lambda: bool(self.ours()), timeout=5.0)
        return float({v.key: v.value for v in self.ours()[-1].values}[
            'real_time_factor_measured'])

    def ours(self) -> list[Any]:
        return [s for _, m in self.diagnostics for s in m.status
                if s.hardware_id == f'{NAMESPACE}/{NODE}']


@pytest.fixture(scope='module')
def rig(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Rig]:
    log = tmp_path_factory.mktemp('sim') / 'sim.log'
    observer = Observer(NAMESPACE, DOMAIN)
    process = start_sim(log, NAMESPACE, '-p', 'sim.real_time_factor:=0.0', domain=DOMAIN)
    rig = Rig(observer, process)
    try:
        observer.spin_until(lambda: len(rig.clock) > 10 or process.poll() is not None,
                            timeout=120.0)
        assert process.poll() is None, log.read_text()
        yield rig
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
        observer.close()


def test_free_run_is_faster_than_real_time(rig: Rig) -> None:
    first = len(rig.clock)
    rig.observer.spin_for(2.0)
    (wall0, clock0), (wall1, clock1) = rig.clock[first], rig.clock[-1]
    factor = (stamp_ns(clock1.clock) - stamp_ns(clock0.clock)) / (wall1 - wall0)
    print(f'free-run real-time factor: {factor:.0f} (clock), {rig.measured():.0f} (node)')
    assert factor > 10.0 and rig.measured() > 10.0


def test_a_frequency_command_keeps_the_force_continuous_and_changes_the_response(
        rig: Rig) -> None:
    # Slow it down to 5 times real time, so that this process receives every sample.
    assert rig.observer.set_parameter('sim.real_time_factor', double(5.0)).successful
    joints = rig.observer.record(JointState, 'joint_states')
    rig.observer.spin_for(1.0)
    excitation = rig.observer.node.create_publisher(Float64MultiArray, 'excitation', 10)
    rig.observer.spin_until(lambda: excitation.get_subscription_count() > 0)
    excitation.publish(Float64MultiArray(data=[0.5, 1.0]))
    rig.observer.spin_until(
        lambda: rig.observer.get_parameter('excitation.frequency').double_value == 1.0)
    rig.observer.spin_for(2.5)

    stamps = np.array([stamp_ns(m.header.stamp) for _, m in joints])
    x = np.array([m.position[0] for _, m in joints])
    force = np.array([m.effort[0] for _, m in joints])
    assert np.all(np.diff(stamps) == 1_000_000_000 // int(RATE)), 'every sample received'
    t = stamps / 1e9
    # The force was 0.5 sin(1.5 t) up to the command; the first sample that is not is
    # the first one after it, and the command took effect at the sample before.
    changed = np.flatnonzero(np.abs(force - 0.5 * np.sin(1.5 * t)) > 1e-6)
    assert len(changed) and changed[0] > 10, 'the command came during the record'
    t_command = t[changed[0] - 1]
    # Continuous: no step larger than |dF/dt| <= P0 Omega allows.
    assert np.max(np.abs(np.diff(force))) <= 0.5 * 1.5 / RATE * 1.001

    params = load(installed('share', 'pendimpact_ros', 'config', 'paper_single.yaml'))
    reference = Simulator(params, sample_rate=RATE)
    reference.advance_to(t_command)
    reference.set_excitation(frequency=1.0)
    expected = reference.advance_to(t[-1]).samples
    unchanged = Simulator(params, sample_rate=RATE).advance_to(t[-1]).samples
    after = t > t_command
    index = np.searchsorted(expected.t, t[after] - 1e-9)
    assert np.allclose(expected.t[index], t[after], atol=1e-9)
    # The node's response is the engine's own, to the tolerance of the integration...
    assert np.max(np.abs(x[after] - expected.x[index])) < 1e-6
    assert np.max(np.abs(force[after] - expected.force[index])) < 1e-9
    # ...and differs from what it would have been without the command.
    later = np.searchsorted(unchanged.t, t[after] - 1e-9)
    assert np.max(np.abs(x[after] - unchanged.x[later])) > 1e-2
    assert math.isclose(rig.observer.get_parameter('excitation.frequency').double_value, 1.0)


def test_sigterm_stops_it_with_exit_code_0(rig: Rig) -> None:
    rig.process.send_signal(signal.SIGTERM)
    assert rig.process.wait(timeout=20) == 0

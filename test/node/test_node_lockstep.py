"""
Lockstep: a skyhook controller in this process drives the installed ``sim`` step by step.

The controller is the law F = -c dx/dt (Karnopp's skyhook damper, 1974) on the
velocity of the joint state it receives, sent as ros2_control's topic interface sends
(helpers.controllers). In lockstep each command advances exactly one publish period, so
the trajectory cannot depend on how fast either side is: two runs give the same bits,
and the same law applied through the engine's Python API gives it to round-off.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
import signal
import subprocess
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from helpers.controllers import TopicController
from helpers.installed import installed
from helpers.node_process import NODE, Observer, stamp_ns, start_sim
import numpy as np
from pendimpact_ros.core import records as R
from pendimpact_ros.core.params import Params
from pendimpact_ros.core.simulator import Simulator
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

#: Skyhook damping coefficient [N s/m], and the steps each run takes.
SKYHOOK = 0.8
STEPS = 300
RATE = 100.0
PERIOD_NS = 10_000_000
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)


def skyhook(steps: int, delay: float) -> Any:
    def law(state: JointState) -> float | None:
        if stamp_ns(state.header.stamp) >= steps * PERIOD_NS:
            return None         # done: the rig should now wait
        time.sleep(delay)       # a slower controller: a think time per step [s]
        return -SKYHOOK * state.velocity[0]
    return law


def statuses(diagnostics: list[tuple[int, DiagnosticArray]], namespace: str,
             after_ns: int = 0) -> list[dict[str, str]]:
    return [{'level': str(int.from_bytes(s.level, 'little') if isinstance(s.level, bytes)
                          else s.level), 'message': s.message,
             **{v.key: v.value for v in s.values}}
            for t, m in diagnostics if t > after_ns for s in m.status
            if s.hardware_id == f'{namespace}/{NODE}']


def stop(process: subprocess.Popen[bytes]) -> None:
    process.send_signal(signal.SIGINT)
    assert process.wait(timeout=30) == 0


def run_skyhook(tmp_path: Path, namespace: str, delay: float = 0.0
                ) -> tuple[list[JointState], list[dict[str, str]]]:
    """Run the rig in lockstep under the skyhook; return its states and its statuses."""
    process = start_sim(tmp_path / f'{namespace.strip("/")}.log', namespace,
                        '-p', 'sim.lockstep:=true', '-p', 'sim.lockstep_timeout:=0.5')
    observer = Observer(namespace)
    try:
        diagnostics = observer.record(DiagnosticArray, '/diagnostics')
        controller = TopicController(observer, skyhook(STEPS, delay), states_qos=RELIABLE)
        controller.wait_for_rig()
        controller.start(0.0)        # at rest: -c * 0
        observer.spin_until(lambda: any(stamp_ns(s.header.stamp) == STEPS * PERIOD_NS
                                        for s in controller.states), timeout=60.0)
        # Silent now: the rig holds (the default) and says so.
        done = time.monotonic_ns()
        observer.spin_until(lambda: any(s['lockstep'] == 'holding'
                                        for s in statuses(diagnostics, namespace, done)),
                            timeout=10.0)
        return controller.states, statuses(diagnostics, namespace, done)
    finally:
        observer.close()
        stop(process)


def by_stamp(states: list[JointState]) -> dict[int, tuple[tuple[float, ...], ...]]:
    return {stamp_ns(s.header.stamp): (tuple(s.position), tuple(s.velocity), tuple(s.effort))
            for s in states}


def test_two_lockstep_runs_are_bit_identical_and_the_engine_gives_them(tmp_path: Path) -> None:
    pid = os.getpid()
    first, held = run_skyhook(tmp_path, f'/test_lockstep_a_{pid}')
    # The second controller takes 3 ms to think at each step: at 100 Hz, a third of real
    # time. Lockstep makes that invisible in the trajectory.
    second, _ = run_skyhook(tmp_path, f'/test_lockstep_b_{pid}', delay=0.003)
    a, b = by_stamp(first), by_stamp(second)
    # Every state from the first step on, stamped exactly k / rate, each once.
    expected = [k * PERIOD_NS for k in range(1, STEPS + 1)]
    assert sorted(set(a) - {0}) == expected and sorted(set(b) - {0}) == expected
    assert len(first) - (0 in a) == STEPS, 'each step published one state'
    assert all(a[k] == b[k] for k in expected), 'the two runs differ'
    # The rig held at the last step, and said so with a WARN.
    status = next(s for s in held if s['lockstep'] == 'holding')
    assert status['sim_time'] == f'{STEPS / RATE:.9g}' and status['level'] == '1'
    assert 'holding' in status['message'] and status['lockstep_steps'] == str(STEPS)

    # The same law through the engine: one period at a time, the force held.
    params = Params.from_yaml(installed('share', 'pendimpact_ros', 'config',
                                        'paper_single.yaml'))
    sim = Simulator(params, sample_rate=RATE)
    rows = [sim.advance_to(0.0).samples.data[-1]]
    for k in range(STEPS):
        sim.set_external_force(-SKYHOOK * rows[-1][R.S_XD])
        rows.append(sim.advance_to((k + 1) / RATE).samples.data[-1])
    engine = np.array(rows[1:])
    rig = np.array([[*a[k][0], *a[k][1], a[k][2][0]] for k in expected])
    # joint_states: positions (x, phi), velocities (xd, phid), the force on the main mass.
    columns = [R.S_X, R.S_S, R.S_XD, R.S_SD, R.S_FORCE]
    np.testing.assert_allclose(rig, engine[:, columns], rtol=0.0, atol=1e-12)
    # And the actuator did act: without it the main mass moves otherwise.
    free = Simulator(params, sample_rate=RATE).advance_to(STEPS / RATE).samples
    assert np.max(np.abs(free.data[1:, R.S_X] - rig[:, 0])) > 1e-3


def test_a_silent_controller_lets_the_rig_run_free_until_it_speaks(tmp_path: Path) -> None:
    namespace = f'/test_lockstep_run_{os.getpid()}'
    process = start_sim(tmp_path / 'sim.log', namespace, '-p', 'sim.lockstep:=true',
                        '-p', 'sim.lockstep_timeout:=1.5', '-p', 'sim.lockstep_on_timeout:=run')
    observer = Observer(namespace)
    try:
        diagnostics = observer.record(DiagnosticArray, '/diagnostics')
        states = observer.record(JointState, 'joint_states')
        controller = TopicController(observer, lambda state: None, states_qos=RELIABLE)
        controller.wait_for_rig()
        # Nothing said: after 1.5 s the rig runs free on the wall clock, and says so.
        observer.spin_until(lambda: any(s['lockstep'] == 'running free'
                                        for s in statuses(diagnostics, namespace)), 20.0)
        free = next(s for s in statuses(diagnostics, namespace)
                    if s['lockstep'] == 'running free')
        assert free['level'] == '1' and 'running free' in free['message']
        observer.spin_until(lambda: len(states) > 0 and stamp_ns(
            states[-1][1].header.stamp) > 50 * PERIOD_NS, 20.0)
        # A step takes it back to lockstep: from the sample reached, exactly one period.
        reply = observer.call(Trigger, f'{NODE}/step', Trigger.Request())
        after = time.monotonic_ns()
        assert reply.success
        observer.spin_for(0.2)
        reached = stamp_ns(states[-1][1].header.stamp)
        n = len(states)
        observer.spin_for(0.4)
        assert len(states) == n, 'time stands still again'
        # The step's reply named the time it stepped to; the rig stayed there, on the grid.
        assert round(json.loads(reply.message)['t'] * 1e9) == reached
        assert reached % PERIOD_NS == 0
        stamps = [stamp_ns(m.header.stamp) for _, m in states]
        assert stamps == sorted(set(stamps)), 'each sample time once, in order'
        observer.spin_until(lambda: any(s['lockstep'] == 'stepping' for s in statuses(
            diagnostics, namespace, after)), 2.0)
    finally:
        observer.close()
        stop(process)

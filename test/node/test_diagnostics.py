"""The node's /diagnostics status, built from a real simulator and pacer, without DDS."""

from __future__ import annotations

from typing import Any

from diagnostic_msgs.msg import DiagnosticStatus
from pendimpact_ros.core.params import Params
from pendimpact_ros.core.simulator import Simulator
from pendimpact_ros.node.diagnostics import DIAGNOSTICS_PERIOD, SimulationDiagnostics
from pendimpact_ros.node.pacing import Pacer
from pendimpact_ros.sinks.worker import SinkStatus
import pytest

COUNTERS = {'ticks': 7, 'overruns': 1, 'backlog_ticks': 2, 'slips': 0, 'impacts': 3,
            'rejected_commands': 4, 'refused_parameter_sets': 5,
            'external_force_timeouts': 6}


class Rig:
    """A simulator at 100 Hz, its pacer at real time, and the status builder."""

    def __init__(self) -> None:
        self.sim = Simulator(Params(), sample_rate=100.0)
        self.pacer = Pacer(100.0, 1.0)
        self.wall = 50.0
        self.diagnostics = SimulationDiagnostics('/rig/pendimpact_sim', wall=self.wall)

    def status(self, wall_elapsed: float, sim_elapsed: float,
               failure: str | None = None) -> tuple[DiagnosticStatus, dict[str, str]]:
        """Let the given wall and simulated time pass, and return the status."""
        self.wall += wall_elapsed
        self.sim.advance_to(self.sim.t + sim_elapsed)
        array = self.diagnostics.build(self.wall, sim=self.sim, pacer=self.pacer,
                                       failure=failure, counters=COUNTERS)
        (status,) = array.status
        stamp: Any = array.header.stamp
        assert stamp.sec + stamp.nanosec * 1e-9 == pytest.approx(self.sim.t, abs=1e-9)
        return status, {v.key: v.value for v in status.values}


def test_a_status_is_due_once_a_period() -> None:
    diagnostics = SimulationDiagnostics('/n', wall=10.0)
    assert not diagnostics.due(10.0 + DIAGNOSTICS_PERIOD * 0.99)
    assert diagnostics.due(10.0 + DIAGNOSTICS_PERIOD)


def test_on_time_it_is_ok_and_reports_the_counters_and_the_factor_measured() -> None:
    rig = Rig()
    status, values = rig.status(0.5, 0.5)
    assert status.level == DiagnosticStatus.OK and status.message == 'running'
    assert status.name == '/rig/pendimpact_sim: simulation'
    assert status.hardware_id == '/rig/pendimpact_sim'
    assert float(values['real_time_factor_measured']) == pytest.approx(1.0, abs=1e-6)
    assert values['state'] == 'running' and values['sim_time'] == '0.5'
    assert {k: int(values[k]) for k in COUNTERS} == COUNTERS
    assert values['excitation_amplitude'] == '0.5' and values['failure'] == ''


def test_behind_real_time_warns_unless_something_stopped_time_in_between() -> None:
    rig = Rig()
    status, values = rig.status(1.0, 0.5)
    assert status.level == DiagnosticStatus.WARN and '0.5 of 1' in status.message
    rig.diagnostics.interrupt()                  # a reset, say
    status, _ = rig.status(1.0, 0.5)
    assert status.level == DiagnosticStatus.OK
    status, _ = rig.status(1.0, 0.5)
    assert status.level == DiagnosticStatus.WARN, 'one period only'
    status, _ = rig.status(1.0, 0.96)
    assert status.level == DiagnosticStatus.OK, 'within 95 % of the target'


def test_paused_is_ok_and_so_is_the_period_it_resumes_in() -> None:
    rig = Rig()
    rig.pacer.pause(True)
    status, values = rig.status(1.0, 0.0)
    assert status.level == DiagnosticStatus.OK and status.message == 'paused'
    assert values['state'] == 'paused'
    rig.pacer.pause(False)
    status, _ = rig.status(1.0, 0.3)
    assert status.level == DiagnosticStatus.OK and status.message == 'running'


def test_a_failure_is_an_error_with_its_reason() -> None:
    rig = Rig()
    status, values = rig.status(1.0, 0.0, failure='non-finite state at t = 0')
    assert status.level == DiagnosticStatus.ERROR
    assert status.message == 'failed: non-finite state at t = 0'
    assert values['state'] == 'failed' and values['failure'] == 'non-finite state at t = 0'


def test_the_tick_lateness_is_the_largest_since_the_last_status() -> None:
    rig = Rig()
    for late_ms in (1.0, 3.25, 2.0):
        rig.pacer.start_tick(0, round(late_ms * 1e6))
    _, values = rig.status(1.0, 1.0)
    assert values['tick_lateness_max_ms'] == '3.250'
    _, values = rig.status(1.0, 1.0)
    assert values['tick_lateness_max_ms'] == '0.000'


def test_each_sink_has_a_status_of_its_own_after_the_simulation() -> None:
    rig = Rig()
    rig.sim.advance_to(0.5)
    keeping_up = SinkStatus(name='recorder')
    behind = SinkStatus(name='rerun view', queued_batches=64, queued_bytes=1 << 20,
                        behind=3.2)
    array = rig.diagnostics.build(rig.wall + 0.5, sim=rig.sim, pacer=rig.pacer, failure=None,
                                  counters=COUNTERS, sinks=[keeping_up, behind])
    simulation, recorder, view = array.status
    assert simulation.name == '/rig/pendimpact_sim: simulation'
    assert (recorder.name, recorder.level, recorder.message) == (
        '/rig/pendimpact_sim: recorder', DiagnosticStatus.OK, 'keeping up')
    assert recorder.hardware_id == '/rig/pendimpact_sim/recorder'
    assert (view.name, view.level) == ('/rig/pendimpact_sim: rerun view', DiagnosticStatus.WARN)
    assert view.hardware_id == '/rig/pendimpact_sim/rerun_view'
    assert view.message == 'behind by 3.2 s (64 batches, 1.0 MiB queued)'
    assert {v.key: v.value for v in view.values}['behind_s'] == '3.200'

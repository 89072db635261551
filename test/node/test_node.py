"""
In-process tests of the sim node, each with a private rclpy Context.

The node runs in this process, spun by an executor together with an observer node
that talks to it over the real topics and services. A recording sink (the node's own
plug-in interface) sees every sample, so that timing and physics can be checked
sample by sample. What needs the installed program as a separate process is in
test_node_process.py.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
import random
import time
from typing import Any, Callable, Iterator

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from helpers.spinning import spin_for, spin_until
import numpy as np
from pendimpact_ros.core import records as R
from pendimpact_ros.core.errors import ConfigError
from pendimpact_ros.core.param_specs import SPECS
from pendimpact_ros.core.params import Params
from pendimpact_ros.core.records import Output
from pendimpact_ros.core.simulator import Status
from pendimpact_ros.node import qos
from pendimpact_ros.node.messages import time_message
from pendimpact_ros.node.sim_node import SimNode
import pytest
from rcl_interfaces.msg import ParameterType
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import SetBool, Trigger

# A domain of this module's own, so that parallel test runs do not hear each other.
DOMAIN = random.SystemRandom().randrange(1, 102)
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

TYPES = {'float': ParameterType.PARAMETER_DOUBLE, 'int': ParameterType.PARAMETER_INTEGER,
         'bool': ParameterType.PARAMETER_BOOL, 'str': ParameterType.PARAMETER_STRING,
         'float[]': ParameterType.PARAMETER_DOUBLE_ARRAY}


class RecordingSink:
    """A sink that keeps everything the node gives it."""

    def __init__(self) -> None:
        self.outputs: list[tuple[Output, Params, int]] = []
        self.commands: list[tuple[str, Any, float]] = []
        self.closed = 0

    def on_output(self, output: Output, params: Params, episode: int) -> None:
        self.outputs.append((output, params, episode))

    def on_command(self, topic: str, message: Any, sim_time: float) -> None:
        self.commands.append((topic, message, sim_time))

    def close(self) -> None:
        self.closed += 1

    def samples(self, episode: int | None = None) -> np.ndarray:
        """Return every sample row received (of one episode), in order."""
        rows = [o.samples.data for o, _, e in self.outputs if episode is None or e == episode]
        return np.concatenate(rows) if rows else np.empty((0, R.NS))

    def segments(self) -> list[tuple[np.ndarray, Params]]:
        """Return the non-empty sample blocks with the parameters in force."""
        return [(o.samples.data, p) for o, p, _ in self.outputs if len(o.samples)]


class Rig:
    """A SimNode and an observer node in a private context, spun by one executor."""

    def __init__(self, **overrides: Any) -> None:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=DOMAIN)
        self.sink = RecordingSink()
        self.node = SimNode(context=self.context, parameter_overrides=[
            Parameter(name, value=value) for name, value in overrides.items()])
        self.node.add_sink(self.sink)
        self.observer = Node('observer', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.executor.add_node(self.observer)
        self.excitation = self.observer.create_publisher(Float64MultiArray, 'excitation',
                                                         qos.COMMANDS)
        self.force = self.observer.create_publisher(WrenchStamped, 'external_force',
                                                    qos.COMMANDS)
        self.diagnostics: list[DiagnosticStatus] = []
        self.observer.create_subscription(
            DiagnosticArray, '/diagnostics', lambda m: self.diagnostics.extend(m.status),
            qos.DIAGNOSTICS)
        self.clients = {name: self.observer.create_client(kind, f'pendimpact_sim/{name}')
                        for name, kind in (('reset', Trigger), ('pause', SetBool),
                                           ('step', Trigger))}

    def spin_until(self, done: Callable[[], bool], timeout: float = 10.0) -> None:
        spin_until(self.executor, done, timeout)

    def spin_for(self, seconds: float) -> None:
        spin_for(self.executor, seconds)

    def call(self, name: str, data: bool | None = None) -> Any:
        """Call ~/reset, ~/pause or ~/step over DDS and return the response."""
        client = self.clients[name]
        self.spin_until(lambda: client.service_is_ready())
        request = client.srv_type.Request()
        if data is not None:
            request.data = data
        future = client.call_async(request)
        self.spin_until(future.done)
        return future.result()

    def publish_excitation(self, *values: float) -> None:
        self.excitation.publish(Float64MultiArray(data=list(values)))

    def publish_force(self, force: float, stamp: float = 0.0) -> None:
        msg = WrenchStamped()
        msg.wrench.force.x = force
        msg.header.stamp = time_message(stamp)
        self.force.publish(msg)

    def wait_for_subscribers(self) -> None:
        self.spin_until(lambda: self.excitation.get_subscription_count() > 0
                        and self.force.get_subscription_count() > 0)

    def pause(self) -> float:
        """Pause the rig and return the simulated time it stopped at."""
        assert self.call('pause', True).success
        self.spin_until(lambda: self.node.counters['ticks'] > 0 and self.node._paused)
        return self.node._sim.t

    def parameter(self, name: str) -> Any:
        return self.node.get_parameter(name).value

    def close(self) -> None:
        self.node.close()
        self.executor.shutdown()
        self.node.destroy_node()
        self.observer.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.fixture
def make_rig() -> Iterator[Callable[..., Rig]]:
    rigs: list[Rig] = []

    def make(**overrides: Any) -> Rig:
        rigs.append(Rig(**overrides))
        return rigs[-1]

    yield make
    for rig in rigs:
        rig.close()


# -- parameters -----------------------------------------------------------------------


def test_every_parameter_is_declared_with_unit_range_and_read_only(make_rig) -> None:
    rig = make_rig()
    for spec in SPECS:
        descriptor = rig.node.describe_parameter(spec.name)
        assert descriptor.type == TYPES[spec.kind], spec.name
        assert descriptor.read_only == spec.read_only, spec.name
        assert f'[{spec.unit}]' in descriptor.description, spec.name
        assert spec.allowed() in descriptor.description, spec.name
        if spec.kind == 'float' and spec.low is not None:
            (span,) = descriptor.floating_point_range
            assert (span.from_value, span.to_value) == (spec.low, spec.high), spec.name
        else:
            assert not descriptor.floating_point_range, spec.name
        value = rig.parameter(spec.name)
        expected = list(spec.default) if spec.kind == 'float[]' else spec.default
        assert (list(value) if spec.kind == 'float[]' else value) == expected, spec.name
    # Structure cannot change at runtime.
    for name in ('absorber.type', 'model.formulation', 'model.integrator', 'sim.publish_rate'):
        assert rig.node.describe_parameter(name).read_only


def test_integers_given_for_floats_are_declared_as_floats(make_rig) -> None:
    rig = make_rig(**{'structure.mass': 2, 'model.gravity': 10,
                      'initial.state': [0, 0, 0, 0], 'external_force.timeout': 1})
    for name, value in (('structure.mass', 2.0), ('model.gravity', 10.0),
                        ('external_force.timeout', 1.0)):
        parameter = rig.node.get_parameter(name)
        assert parameter.type_ == Parameter.Type.DOUBLE and parameter.value == value
    assert rig.node.get_parameter('initial.state').type_ == Parameter.Type.DOUBLE_ARRAY
    assert rig.node.params['model.gravity'] == 10.0


@pytest.mark.parametrize('overrides, named', [
    ({'absorber.type': 'triple'}, 'absorber.type'),
    ({'structure.mass': 0.0}, 'structure.mass'),
    ({'sim.publish_clock': 'yes'}, 'sim.publish_clock'),
    ({'initial.state': [0.0, 0.0, -0.1, 0.0]}, 'initial.state'),
])
def test_invalid_parameters_at_start_are_refused_with_the_name(
        overrides: dict[str, Any], named: str) -> None:
    context = Context()
    rclpy.init(context=context, domain_id=DOMAIN)
    try:
        with pytest.raises(ConfigError, match=named.replace('.', r'\.')):
            SimNode(context=context, parameter_overrides=[
                Parameter(n, value=v) for n, v in overrides.items()])
    finally:
        rclpy.try_shutdown(context=context)


def test_the_file_section_applies_in_a_namespace_and_typos_are_named(
        tmp_path: Path, capfd: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / 'rig.yaml'
    path.write_text('pendimpact_sim:\n  ros__parameters:\n'
                    '    sim: {publish_rate: 50.0}\n'
                    '    excitation: {frequency: 1.2, amplitude: 0.6}\n'
                    '    absorber: {mas_ratio: 0.05}\n'
                    '    use_sim_time: false\n')
    context = Context()
    rclpy.init(context=context, domain_id=DOMAIN)
    try:
        node = SimNode(context=context, namespace='rig1', param_files=[str(path)],
                       parameter_overrides=[Parameter('excitation.amplitude', value=0.7)])
        assert node.get_parameter('sim.publish_rate').value == 50.0
        assert node.get_parameter('excitation.frequency').value == 1.2
        assert node.get_parameter('excitation.amplitude').value == 0.7, 'overrides win'
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    err = capfd.readouterr().err
    assert "unknown parameter 'absorber.mas_ratio'; did you mean 'absorber.mass_ratio'" in err
    assert 'use_sim_time' not in err


@pytest.mark.parametrize('line, named', [
    ('structure: {mass: abc}', 'structure.mass'),
    ('structure: {mass: true}', 'structure.mass'),
    ('initial: {state: 5}', 'initial.state'),
])
def test_a_bad_value_in_the_file_section_is_refused_with_the_name(
        tmp_path: Path, line: str, named: str) -> None:
    path = tmp_path / 'rig.yaml'
    path.write_text(f'pendimpact_sim:\n  ros__parameters:\n    {line}\n')
    context = Context()
    rclpy.init(context=context, domain_id=DOMAIN)
    try:
        with pytest.raises(ConfigError, match=f'rig.yaml: {named}'.replace('.', r'\.')):
            SimNode(context=context, namespace='rig1', param_files=[str(path)])
    finally:
        rclpy.try_shutdown(context=context)


def test_the_file_section_reads_numbers_as_ros_does(tmp_path: Path) -> None:
    # 1e-8 (no decimal point) is a string to YAML 1.1, a double to ROS.
    path = tmp_path / 'rig.yaml'
    path.write_text('pendimpact_sim:\n  ros__parameters:\n    model: {rtol: 1e-8}\n')
    context = Context()
    rclpy.init(context=context, domain_id=DOMAIN)
    try:
        node = SimNode(context=context, namespace='rig1', param_files=[str(path)])
        assert node.get_parameter('model.rtol').value == 1e-8
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


def test_runtime_sets_are_checked_and_applied_at_the_next_tick(make_rig) -> None:
    rig = make_rig(**{'sim.real_time_factor': 1.0})
    rig.spin_until(lambda: rig.node.counters['ticks'] > 0)
    # An integer for a float is accepted and stored as a float.
    (result,) = rig.node.set_parameters([Parameter('excitation.frequency', value=2)])
    assert result.successful
    parameter = rig.node.get_parameter('excitation.frequency')
    assert parameter.type_ == Parameter.Type.DOUBLE and parameter.value == 2.0
    # Accepted, not yet in force: that happens at the next tick.
    assert rig.node.params['excitation.frequency'] == 1.5
    ticks = rig.node.counters['ticks']
    rig.spin_until(lambda: rig.node.counters['ticks'] > ticks)
    assert rig.node.params['excitation.frequency'] == 2.0
    assert rig.node._sim.excitation == (0.5, 2.0)

    refused = rig.node.counters['refused_parameter_sets']
    # An open bound: rclpy's closed range lets 0 through, the validation does not.
    (result,) = rig.node.set_parameters([Parameter('structure.mass', value=0.0)])
    assert not result.successful
    assert 'structure.mass' in result.reason and '(0, 1e+09]' in result.reason
    assert rig.node.counters['refused_parameter_sets'] == refused + 1
    # One bad value spoils an atomic set: nothing of it changes.
    result = rig.node.set_parameters_atomically([
        Parameter('excitation.amplitude', value=0.7),
        Parameter('absorber.restitution', value=1.5)])
    assert not result.successful and 'absorber.restitution' in result.reason
    assert rig.parameter('excitation.amplitude') == 0.5
    assert rig.parameter('absorber.restitution') == 0.6
    # Structure is read-only.
    (result,) = rig.node.set_parameters([Parameter('model.integrator', value='euler')])
    assert not result.successful and 'read-only' in result.reason
    rig.spin_for(0.1)
    assert rig.node.params['structure.mass'] == 1.0
    assert rig.node.params['excitation.amplitude'] == 0.5


def test_stops_that_would_exclude_the_absorber_are_refused(make_rig) -> None:
    # Launched at 0.5 rad/s from the vertical, the pendulum swings out towards +alpha.
    rig = make_rig(**{'absorber.type': 'double', 'absorber.clearance_angle': 0.1,
                      'initial.state': [0.0, 0.0, 0.0, 0.5]})
    rig.spin_until(lambda: rig.node._sim.state[2] > 0.04)
    rig.pause()
    phi = rig.node._sim.state[2]
    # The initial state (at the vertical) fits the new stops; the present one does not.
    (result,) = rig.node.set_parameters([
        Parameter('absorber.clearance_angle', value=0.9 * phi)])
    assert not result.successful and 'outside' in result.reason
    assert rig.parameter('absorber.clearance_angle') == 0.1
    (result,) = rig.node.set_parameters([
        Parameter('absorber.clearance_angle', value=1.1 * phi)])
    assert result.successful


# -- time -----------------------------------------------------------------------------


def test_samples_are_on_the_grid_without_gaps_and_in_real_time(make_rig) -> None:
    rig = make_rig(**{'sim.publish_rate': 200.0})
    start = time.monotonic()
    rig.spin_for(1.5)
    wall = time.monotonic() - start
    t = rig.sink.samples()[:, R.S_T]
    k = np.round(t * 200.0)
    assert np.array_equal(k, np.arange(len(k))), 'samples k / rate from k = 0, none missing'
    assert np.all(t == k / 200.0)
    # Real time: the simulated time lags the wall time by the startup only (it counts
    # from the timer slot of the first tick, which may be up to a period before it ran).
    assert wall - 0.3 < t[-1] <= wall + 1.0 / 200.0


def test_an_overrun_is_counted_and_caught_up_and_a_stall_is_dropped(make_rig) -> None:
    rig = make_rig(**{'sim.publish_rate': 100.0})
    rig.spin_until(lambda: rig.node._sim.t >= 0.2)
    stalls: list[float] = []

    class Stalling:
        """A sink that holds up the tick it is called from, as a busy machine would."""

        def on_output(self, output: Output, params: Params, episode: int) -> None:
            if stalls:
                time.sleep(stalls[-1])
                stalls.pop()

        def on_command(self, topic: str, message: Any, sim_time: float) -> None:
            pass

        def close(self) -> None:
            pass

    rig.node.add_sink(Stalling())
    stalls.append(0.25)
    rig.spin_until(lambda: not stalls)
    rig.spin_for(0.1)
    counters = rig.node.counters
    assert counters['overruns'] >= 20 and counters['slips'] == 0, counters
    # Caught up: the simulated time is back with the wall time.
    lag = time.monotonic() - rig.node._sim.t
    stalls.append(1.5)
    rig.spin_until(lambda: not stalls)
    rig.spin_for(0.1)
    assert rig.node.counters['slips'] == 1
    # Dropped: the simulated time now lags by the stall.
    assert time.monotonic() - rig.node._sim.t == pytest.approx(lag + 1.5, abs=0.1)
    t = rig.sink.samples()[:, R.S_T]
    assert np.array_equal(np.round(t * 100.0), np.arange(len(t))), 'no sample skipped'


def test_the_ticks_do_not_wait_for_the_executor(make_rig) -> None:
    # The timing thread ticks and publishes on its own: an executor held up (here: not
    # spun at all) holds up the callbacks, not the simulation.
    rig = make_rig(**{'sim.publish_rate': 200.0})
    rig.spin_until(lambda: rig.node._sim.t >= 0.1)
    before = len(rig.sink.samples())
    time.sleep(0.3)
    assert len(rig.sink.samples()) > before
    rig.spin_for(0.1)
    t = rig.sink.samples()[:, R.S_T]
    assert np.array_equal(np.round(t * 200.0), np.arange(len(t))), 'none skipped, none twice'
    assert np.all(t == np.round(t * 200.0) / 200.0), 'stamps exact'


def test_the_real_time_factor_can_change_while_running(make_rig) -> None:
    rig = make_rig(**{'sim.real_time_factor': 1.0})
    rig.spin_until(lambda: rig.node._sim.t >= 0.1)
    rig.node.set_parameters([Parameter('sim.real_time_factor', value=5)])
    rig.spin_for(0.05)
    t0, wall0 = rig.node._sim.t, time.monotonic()
    rig.spin_for(1.0)
    rate = (rig.node._sim.t - t0) / (time.monotonic() - wall0)
    assert 4.5 < rate < 5.5


def test_free_run_is_faster_than_real_time(make_rig) -> None:
    rig = make_rig(**{'sim.real_time_factor': 0.0})
    rig.spin_for(0.5)
    start, wall = rig.node._sim.t, time.monotonic()
    rig.spin_for(1.0)
    assert (rig.node._sim.t - start) / (time.monotonic() - wall) > 20.0


# -- commands -------------------------------------------------------------------------


def _phase_at(theta: float, target: float) -> float:
    """Return how far ``theta`` is past ``target`` along the cycle, in (-pi, pi]."""
    return math.remainder(theta - target, 2.0 * math.pi)


def test_an_excitation_phase_sets_when_the_change_happens(make_rig) -> None:
    rig = make_rig(**{'sim.real_time_factor': 10.0})
    rig.wait_for_subscribers()
    rig.pause()
    rig.publish_excitation(0.5, 1.0, 0.25)       # replaced before it happens
    rig.publish_excitation(0.8, 1.0, math.pi / 2)
    rig.spin_until(lambda: sum(1 for c in rig.sink.commands if c[0] == 'excitation') == 2)
    rig.spin_for(0.2)
    # Waiting for its phase: the parameters tell what is in force, the old values.
    assert rig.parameter('excitation.frequency') == 1.5
    assert rig.parameter('excitation.amplitude') == 0.5
    assert rig.call('pause', False).success
    rig.spin_until(lambda: rig.parameter('excitation.frequency') == 1.0, timeout=20.0)
    assert rig.parameter('excitation.amplitude') == 0.8
    rig.spin_for(0.2)
    segments = rig.sink.segments()
    frequencies = [p['excitation.frequency'] for _, p in segments]
    assert set(frequencies) == {1.5, 1.0}, 'the replaced command never took effect'
    switch = frequencies.index(1.0)
    before, after = segments[switch - 1][0][-1], segments[switch][0][0]
    # The switch time seen from both sides: theta reached pi/2 there, exactly.
    t_before = before[R.S_T] - _phase_at(before[R.S_THETA], math.pi / 2) / 1.5
    t_after = after[R.S_T] - _phase_at(after[R.S_THETA], math.pi / 2) / 1.0
    assert abs(t_before - t_after) < 1e-9
    assert before[R.S_T] <= t_after <= after[R.S_T]
    # The force follows the new amplitude from there: 0.8 sin(theta).
    assert after[R.S_FORCE] == pytest.approx(0.8 * math.sin(after[R.S_THETA]), abs=1e-12)


def test_an_amplitude_change_at_phase_zero_keeps_the_force_continuous(make_rig) -> None:
    rig = make_rig(**{'sim.real_time_factor': 10.0, 'sim.publish_rate': 1000.0})
    rig.wait_for_subscribers()
    rig.spin_until(lambda: rig.node._sim.t > 1.0)
    rig.publish_excitation(2.0, 1.5, 0.0)
    rig.spin_until(lambda: rig.parameter('excitation.amplitude') == 2.0, timeout=20.0)
    rig.spin_for(0.1)
    force = rig.sink.samples()[:, R.S_FORCE]
    # |dF/dt| <= P0 Omega: no step larger than that bound allows at 1 kHz.
    assert np.max(np.abs(np.diff(force))) <= 2.0 * 1.5 / 1000.0 * 1.001


def test_bad_excitation_commands_are_refused_and_counted(make_rig) -> None:
    rig = make_rig(**{'sim.real_time_factor': 1.0})
    rig.wait_for_subscribers()
    bad = [(1.0,), (1.0, 1.0, 0.0, 0.0), (math.nan, 1.5), (0.5, math.inf),
           (-0.5, 1.5), (0.5, 0.0), (0.5, 1e9, 0.0)]
    for values in bad:
        rig.publish_excitation(*values)
    rig.spin_until(lambda: rig.node.counters['rejected_commands'] == len(bad))
    rig.spin_for(0.1)
    assert rig.node.counters['rejected_commands'] == len(bad)
    assert rig.parameter('excitation.amplitude') == 0.5
    assert rig.parameter('excitation.frequency') == 1.5
    assert rig.node._inputs.switch is None


def test_external_force_is_held_for_its_timeout_then_dropped(make_rig) -> None:
    rig = make_rig(**{'sim.real_time_factor': 10.0, 'external_force.timeout': 0.5})
    rig.wait_for_subscribers()
    t0 = rig.pause()
    rig.publish_force(2.0)
    rig.spin_until(lambda: any(c[0] == 'external_force' for c in rig.sink.commands))
    assert rig.sink.commands[-1][2] == t0
    assert rig.call('pause', False).success
    rig.spin_until(lambda: rig.node._sim.t > t0 + 1.0)
    rows = rig.sink.samples()
    t = rows[:, R.S_T]
    external = rows[:, R.S_FORCE] - 0.5 * np.sin(rows[:, R.S_THETA])
    # Held from t0 (the sample at t0 was taken before) to t0 + 0.5; a sample that falls
    # on either end by round-off may show either value.
    held = (t > t0 + 1e-9) & (t < t0 + 0.5 - 1e-9)
    free = (t < t0 - 1e-9) | (t > t0 + 0.5 + 1e-9)
    assert held.sum() == 49 and np.allclose(external[held], 2.0, atol=1e-12)
    assert np.allclose(external[free], 0.0, atol=1e-12)
    assert rig.node.counters['external_force_timeouts'] == 1


def test_stale_and_future_force_messages_are_refused(make_rig) -> None:
    rig = make_rig(**{'sim.real_time_factor': 10.0, 'external_force.timeout': 0.5})
    rig.wait_for_subscribers()
    rig.spin_until(lambda: rig.node._sim.t > 2.0)
    t0 = rig.pause()
    rig.publish_force(1.0, stamp=t0 - 1.0)       # older than its timeout
    rig.publish_force(1.0, stamp=t0 + 100.0)     # a wall-clock stamp, say
    rig.publish_force(math.nan)
    rig.publish_force(1e13)
    rig.spin_until(lambda: rig.node.counters['rejected_commands'] == 4)
    rig.publish_force(1.0, stamp=t0 - 0.2)       # within its timeout: held 0.3 s more
    rig.spin_until(lambda: rig.node._sim.external_force == 1.0)
    assert rig.call('pause', False).success
    rig.spin_until(lambda: rig.node._sim.t > t0 + 0.5)
    assert rig.node.counters['external_force_timeouts'] == 1
    rows = rig.sink.samples()
    t = rows[:, R.S_T]
    external = rows[:, R.S_FORCE] - 0.5 * np.sin(rows[:, R.S_THETA])
    assert np.allclose(external[(t > t0 + 1e-9) & (t < t0 + 0.3 - 1e-9)], 1.0, atol=1e-12)
    assert np.allclose(external[(t < t0 - 1e-9) | (t > t0 + 0.3 + 1e-9)], 0.0, atol=1e-12)


def test_a_zero_timeout_holds_the_force(make_rig) -> None:
    rig = make_rig(**{'sim.real_time_factor': 0.0, 'external_force.timeout': 0})
    rig.wait_for_subscribers()
    rig.publish_force(-1.5)
    rig.spin_until(lambda: rig.node._sim.external_force == -1.5)
    t0 = rig.node._sim.t
    rig.spin_until(lambda: rig.node._sim.t > t0 + 100.0)
    assert rig.node._sim.external_force == -1.5


def test_pause_step_and_resume(make_rig) -> None:
    rig = make_rig(**{'sim.publish_rate': 50.0})
    response = rig.call('step')
    assert not response.success and 'not paused' in response.message
    t0 = rig.pause()
    assert abs(t0 * 50.0 - round(t0 * 50.0)) < 1e-9, 'paused on the sample grid'
    count = len(rig.sink.samples())
    rig.spin_for(0.3)
    assert len(rig.sink.samples()) == count and rig.node._sim.t == t0
    for _ in range(3):
        assert rig.call('step').success
    rig.spin_for(0.1)
    t = rig.sink.samples()[count:, R.S_T]
    assert np.allclose(t, t0 + np.arange(1, 4) / 50.0, atol=1e-12)
    assert rig.call('pause', False).success
    rig.spin_for(0.3)
    t = rig.sink.samples()[:, R.S_T]
    assert np.array_equal(np.round(t * 50.0), np.arange(len(t)))


def test_the_service_replies_carry_their_data_as_json_fields(make_rig) -> None:
    rig = make_rig(**{'sim.publish_rate': 50.0})
    refused = json.loads(rig.call('step').message)
    assert refused['refused'] == 'not_paused' and 'not paused' in refused['text']
    response = rig.call('pause', True)
    paused = json.loads(response.message)
    assert response.success and paused['paused'] is True
    rig.spin_until(lambda: rig.node._paused)
    t0 = rig.node._sim.t
    assert paused['t'] == t0, 'paused at the time its reply names'
    steps = [json.loads(rig.call('step').message)['t'] for _ in range(3)]
    assert steps == [(round(t0 * 50.0) + k) / 50.0 for k in (1, 2, 3)]
    rig.spin_for(0.1)
    assert rig.node._sim.t == steps[-1], 'each reply names the time its step reaches'
    reset = json.loads(rig.call('reset').message)
    assert reset['episode'] == 1 and reset['t'] == steps[-1]
    assert reset['text'] == f'episode 1 starts from initial.state at t = {steps[-1]:.9g} s'


def test_each_queued_reset_names_the_episode_it_starts(make_rig) -> None:
    rig = make_rig()
    rig.pause()
    # Two resets before the tick applies either: two episodes, one after the other.
    replies = [rig.node._on_reset(Trigger.Request(), Trigger.Response()) for _ in range(2)]
    assert [json.loads(r.message)['episode'] for r in replies] == [1, 2]
    rig.spin_until(lambda: rig.node._sim.episode == 2)


def test_a_set_after_a_queued_reset_is_checked_in_the_state_the_reset_gives(
        make_rig) -> None:
    # As in the test above: the pendulum swings out past 0.9 phi, then new stops at
    # 0.9 phi would not hold it, but they hold the initial state a reset puts it in.
    rig = make_rig(**{'absorber.type': 'double', 'absorber.clearance_angle': 0.1,
                      'initial.state': [0.0, 0.0, 0.0, 0.5]})
    rig.spin_until(lambda: rig.node._sim.state[2] > 0.04)
    rig.pause()
    narrow = [Parameter('absorber.clearance_angle', value=0.9 * rig.node._sim.state[2])]
    (result,) = rig.node.set_parameters(narrow)
    assert not result.successful and 'reset first' in result.reason
    # The reset queued, not yet applied (no tick in between): the set is accepted.
    rig.node._on_reset(Trigger.Request(), Trigger.Response())
    (result,) = rig.node.set_parameters(narrow)
    assert result.successful, result.reason
    rig.spin_until(lambda: rig.node.params['absorber.clearance_angle'] == narrow[0].value)
    assert rig.node._sim.episode == 1 and rig.node._sim.state == (0.0, 0.0, 0.0, 0.5)


def test_reset_restarts_the_mechanism_and_keeps_time(make_rig) -> None:
    rig = make_rig(**{'sim.real_time_factor': 0.0})
    rig.spin_until(lambda: rig.node._sim.t > 30.0)
    response = rig.call('reset')
    assert response.success and 'episode 1' in response.message
    rig.spin_until(lambda: any(e == 1 for _, _, e in rig.sink.outputs))
    (reset_at,) = [t for topic, _, t in rig.sink.commands if topic == '~/reset']
    first = rig.sink.samples(episode=1)[0]
    last_before = rig.sink.samples(episode=0)[-1]
    # Time goes on (no time sampled twice); the mechanism starts again from rest at
    # phase 0, so one sample later it has barely moved.
    assert last_before[R.S_T] == reset_at
    assert first[R.S_T] == pytest.approx(reset_at + 0.01, abs=1e-12)
    assert first[R.S_THETA] == pytest.approx(1.5 * 0.01, abs=1e-12)
    assert abs(first[R.S_X]) < 1e-5
    assert np.max(np.abs(rig.sink.samples(episode=0)[:, R.S_X])) > 0.1
    assert rig.node._sim.episode == 1


def test_a_non_finite_state_stops_with_an_error_and_reset_recovers(make_rig) -> None:
    # The explicit Euler scheme with a step far beyond its stability limit
    # (natural frequency 100 rad/s, step 0.1 s) grows by ~100 a step: it overflows.
    # At 100 times real time it fails some 0.15 s after each start.
    rig = make_rig(**{'sim.real_time_factor': 100.0, 'model.integrator': 'euler',
                      'model.euler_step': 0.1, 'structure.natural_frequency': 100.0,
                      'absorber.type': 'none'})
    rig.spin_until(lambda: rig.node.status == Status.FAILED)
    rig.spin_until(lambda: any(s.level == DiagnosticStatus.ERROR for s in rig.diagnostics))
    error = [s for s in rig.diagnostics if s.level == DiagnosticStatus.ERROR][0]
    assert 'non-finite' in error.message
    t_failed = rig.node._sim.t
    ticks = rig.node.counters['ticks']
    rig.spin_for(0.2)
    assert rig.node.counters['ticks'] > ticks, 'the node is alive'
    assert rig.node._sim.t == t_failed, 'and the simulation stopped'
    assert rig.call('reset').success
    rig.spin_until(lambda: rig.node.status == Status.OK)
    rig.spin_until(lambda: len(rig.sink.samples(episode=1)) > 0)
    first = rig.sink.samples(episode=1)[0]
    assert abs(first[R.S_X]) < 1e-6 and first[R.S_T] - t_failed < 0.02


def test_sinks_get_commands_and_a_failing_sink_is_dropped(make_rig) -> None:
    rig = make_rig(**{'sim.real_time_factor': 1.0})

    class Broken(RecordingSink):
        def on_output(self, output: Output, params: Params, episode: int) -> None:
            raise RuntimeError('disk full')

    broken = Broken()
    rig.node.add_sink(broken)
    rig.wait_for_subscribers()
    rig.spin_until(lambda: len(rig.sink.outputs) > 1)
    rig.publish_excitation(0.5, 1.2)
    rig.call('pause', True)
    rig.spin_until(lambda: len(rig.sink.commands) == 2)
    assert [c[0] for c in rig.sink.commands] == ['excitation', '~/pause']
    assert list(rig.sink.commands[0][1].data) == [0.5, 1.2]
    assert broken not in rig.node._sinks and rig.node.counters['ticks'] > 0
    rig.node.close()
    rig.node.close()
    assert rig.sink.closed == 1

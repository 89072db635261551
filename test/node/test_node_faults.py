"""
The installed ``sim`` under bursts of calls and commands: every one answered or counted.

One node process (config/paper_single.yaml as installed, 100 Hz, real time) serves the
tests of this module in order, observed over DDS from a private context on a domain of
this module's own. The limits asserted are those docs/node.md states: 1,000 calls in
flight per service, at most 100 steps queued before a tick (then ``busy``), commands at
up to 1 kHz per topic; and the diagnostics keys of the refusals by kind.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
import time
from typing import Any, Iterator

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from helpers.node_process import DOMAIN, double, NODE, Observer, start_sim
from pendimpact_ros.node.sim_node import MAX_QUEUED_STEPS, SimNode
import pytest
from rcl_interfaces.msg import ParameterType, ParameterValue
import rclpy
from rclpy.context import Context
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import SetBool, Trigger

pytestmark = pytest.mark.faults

NAMESPACE = f'/test_node_faults_{os.getpid()}'
PERIOD = 0.01                # 1 / sim.publish_rate of config/paper_single.yaml [s]
# docs/node.md: a client that sends a burst needs a reply queue as deep as the burst.
DEEP = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
COMMAND_RATE = 1000.0        # docs/node.md: the highest rate per command topic [1/s]


class Rig:
    """The sim process and an observer with deep clients and publishers."""

    def __init__(self, log: Path) -> None:
        self.log = log
        self.observer = Observer(NAMESPACE)
        node = self.observer.node
        self.joints = self.observer.record(JointState, 'joint_states')
        self.diagnostics = self.observer.record(DiagnosticArray, '/diagnostics')
        self.excitation = node.create_publisher(Float64MultiArray, 'excitation', DEEP)
        self.force = node.create_publisher(WrenchStamped, 'external_force', DEEP)
        self.step = node.create_client(Trigger, f'{NODE}/step', qos_profile=DEEP)
        self.reset = node.create_client(Trigger, f'{NODE}/reset', qos_profile=DEEP)
        self.process = start_sim(log, NAMESPACE)

    def burst(self, client: Any, calls: int) -> list[Any]:
        """Send ``calls`` requests at once; return the replies that came within 15 s."""
        self.observer.spin_until(client.service_is_ready)
        futures = [client.call_async(Trigger.Request()) for _ in range(calls)]
        try:
            self.observer.spin_until(lambda: all(f.done() for f in futures), timeout=15.0)
        except Exception:
            pass        # counted below
        return [f.result() for f in futures if f.done()]

    def counters(self) -> dict[str, int]:
        """Return the integer values of the last status of the node received."""
        ours = [s for _, m in self.diagnostics for s in m.status
                if s.hardware_id == f'{NAMESPACE}/{NODE}']
        assert ours, 'no diagnostics yet'
        return {v.key: int(v.value) for v in ours[-1].values if v.value.isdigit()}

    def counters_once(self, done: Any, timeout: float = 10.0) -> dict[str, int]:
        """Wait until ``done(counters)`` holds for a status received from now on."""
        since = len(self.diagnostics)

        def holds() -> bool:
            return len(self.diagnostics) > since and done(self.counters())
        try:
            self.observer.spin_until(holds, timeout=timeout)
        except Exception:
            pass        # the caller's assertion says what differs
        return self.counters()

    def fresh_counters(self) -> dict[str, int]:
        return self.counters_once(lambda c: True)


@pytest.fixture(scope='module')
def rig(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Rig]:
    rig = Rig(tmp_path_factory.mktemp('sim') / 'sim.log')
    try:
        # The first start after a build compiles the engine (numba caches it after).
        rig.observer.spin_until(lambda: bool(rig.joints) or rig.process.poll() is not None,
                                timeout=120.0)
        assert rig.process.poll() is None, rig.log.read_text(errors='replace')
        yield rig
    finally:
        if rig.process.poll() is None:
            rig.process.kill()
            rig.process.wait()
        rig.observer.close()


def test_forty_concurrent_steps_while_paused_are_all_answered(rig: Rig) -> None:
    assert rig.observer.call(SetBool, f'{NODE}/pause', SetBool.Request(data=True)).success
    rig.observer.spin_for(0.3)
    paused_at = round(rig.joints[-1][1].header.stamp.sec
                      + rig.joints[-1][1].header.stamp.nanosec * 1e-9, 9)
    count = len(rig.joints)
    replies = rig.burst(rig.step, 40)
    assert len(replies) == 40, f'{len(replies)} of 40 calls answered'
    assert all(r.success for r in replies), [r.message for r in replies if not r.success]
    # Each step one period after the steps queued before it: 40 distinct times.
    times = sorted(json.loads(r.message)['t'] for r in replies)
    assert times == pytest.approx([paused_at + k * PERIOD for k in range(1, 41)], abs=1e-9)
    rig.observer.spin_until(lambda: len(rig.joints) >= count + 40)
    assert len(rig.joints) == count + 40


def test_a_step_burst_beyond_the_bound_is_answered_with_busy_refusals(rig: Rig) -> None:
    replies = rig.burst(rig.step, 400)
    assert len(replies) == 400, f'{len(replies)} of 400 calls answered'
    refused = [json.loads(r.message) for r in replies if not r.success]
    assert all(m['refused'] == 'busy' and m['queued'] >= 100 for m in refused), refused[:3]


def test_steps_queued_beyond_the_bound_are_refused_busy_with_the_count() -> None:
    # In this process, without spinning: no tick takes the queue between the calls, as
    # happens when a burst outruns the ticks (over DDS the node usually keeps up).
    context = Context()
    rclpy.init(context=context, domain_id=DOMAIN % 101 + 1)    # not the process's
    try:
        node = SimNode(context=context, parameter_overrides=[
            Parameter('sim.start_paused', value=True)])
        try:
            replies = [node._on_step(Trigger.Request(), Trigger.Response())
                       for _ in range(MAX_QUEUED_STEPS + 2)]
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    assert MAX_QUEUED_STEPS == 100                  # docs/node.md
    assert all(r.success for r in replies[:MAX_QUEUED_STEPS])
    for reply in replies[MAX_QUEUED_STEPS:]:
        message = json.loads(reply.message)
        assert not reply.success
        assert (message['refused'], message['queued']) == ('busy', MAX_QUEUED_STEPS)


def test_ten_quick_resets_each_name_the_episode_they_start(rig: Rig) -> None:
    before = rig.fresh_counters()['episode']
    replies = rig.burst(rig.reset, 10)
    assert len(replies) == 10 and all(r.success for r in replies)
    episodes = sorted(json.loads(r.message)['episode'] for r in replies)
    assert episodes == list(range(before + 1, before + 11))
    after = rig.counters_once(lambda c: c['episode'] == before + 10)
    assert after['episode'] == before + 10


def test_a_burst_of_commands_at_the_documented_rate_is_all_applied_or_counted(
        rig: Rig) -> None:
    rig.observer.spin_until(lambda: rig.excitation.get_subscription_count() > 0
                            and rig.force.get_subscription_count() > 0)
    before = rig.fresh_counters()
    sent = 1000
    invalid = 0
    start = time.monotonic()
    for i in range(sent):
        # Every tenth excitation has a NaN: refused, and counted as such.
        bad = i % 10 == 9
        invalid += bad
        amplitude = math.nan if bad else 0.3 + 0.2 * i / sent
        rig.excitation.publish(Float64MultiArray(data=[amplitude, 1.5]))
        force = WrenchStamped()
        force.wrench.force.x = 0.01 * (i % 7)
        rig.force.publish(force)
        while time.monotonic() < start + (i + 1) / COMMAND_RATE:
            pass
    last_amplitude = 0.3 + 0.2 * (sent - 2) / sent

    def delta(counters: dict[str, int], key: str) -> int:
        return counters[key] - before[key]
    after = rig.counters_once(lambda c: delta(c, 'commands_excitation') == sent
                              and delta(c, 'commands_external_force') == sent)
    assert delta(after, 'commands_excitation') == sent
    assert delta(after, 'commands_external_force') == sent
    assert delta(after, 'refused_commands_excitation') == invalid
    assert delta(after, 'refused_commands_external_force') == 0
    assert delta(after, 'refused_parameter_sets') == 0
    amplitude = rig.observer.get_parameter('excitation.amplitude').double_value
    assert amplitude == pytest.approx(last_amplitude, abs=1e-12)


def test_refused_sets_are_counted_once_by_kind_rclpys_own_too(rig: Rig) -> None:
    before = rig.fresh_counters()
    text = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value='euler')
    refusals = [
        ('model.integrator', text, 'read_only'),
        ('excitation.frequency', text, 'type'),
        ('excitation.frequency', double(-1.0), 'range'),       # below the closed [0, 1e4]
        ('absorber.restitution', double(1.5), 'range'),
        ('structure.mass', double(0.0), 'validation'),          # an open bound: mass > 0
        ('no.such_parameter', double(1.0), 'undeclared'),
    ]
    for name, value, _ in refusals:
        result = rig.observer.set_parameter(name, value)
        assert not result.successful and result.reason, name
    # A frequency of 0 refused by the validation of its set: one refused command, no set.
    rig.excitation.publish(Float64MultiArray(data=[0.5, 0.0]))
    kinds = ('read_only', 'type', 'range', 'validation', 'undeclared', 'other')
    expected = {f'refused_parameter_sets_by_{k}': sum(1 for *_, kind in refusals if kind == k)
                for k in kinds}
    expected['refused_parameter_sets'] = len(refusals)
    expected['refused_commands_excitation'] = 1
    expected['rejected_commands'] = 1

    def deltas(counters: dict[str, int]) -> dict[str, int]:
        return {key: counters[key] - before[key] for key in expected}
    after = rig.counters_once(lambda c: deltas(c) == expected)
    assert deltas(after) == expected

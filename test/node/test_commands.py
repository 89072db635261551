"""The node's typed commands, their queue, the checks of the topics' data and the replies."""

from __future__ import annotations

import json
import math

from pendimpact_ros.core.params import Params
from pendimpact_ros.node.commands import (
    Command, CommandQueue, Excitation, excitation_error, external_force_error, ExternalForce,
    MAX_FORCE, Pause, pause_reply, refusal, Reset, reset_reply, SetParams, Step, step_reply)
import pytest


def test_the_queue_gives_its_commands_in_arrival_order_once() -> None:
    queue = CommandQueue()
    commands: list[Command] = [Pause(True), SetParams(Params()), Step(),
                               ExternalForce(1.0, 2.0), Step(),
                               Excitation(0.5, 1.0, 0.25), Reset((0.0,) * 4)]
    for command in commands:
        queue.put(command)
    assert len(queue) == len(commands)
    assert queue.count(Step) == 2 and queue.count(Reset) == 1 and queue.count(Pause) == 1
    assert queue.take() == commands
    assert queue.take() == [] and queue.count(Step) == 0


@pytest.mark.parametrize('paused_now, queued, expected', [
    (False, [], False),
    (True, [], True),
    (False, [Pause(True)], True),
    (True, [Pause(False), Step(), Pause(True)], True),
    (True, [Pause(True), Reset((0.0,) * 4), Pause(False)], False),
])
def test_paused_after_is_the_last_pause_queued(paused_now: bool, queued: list[Command],
                                               expected: bool) -> None:
    queue = CommandQueue()
    for command in queued:
        queue.put(command)
    assert queue.paused_after(paused_now) is expected


@pytest.mark.parametrize('values, wrong', [
    ([1.0], '1 values'), ([1.0, 1.0, 0.0, 0.0], '4 values'), ([math.nan, 1.5], 'finite'),
    ([0.5, math.inf], 'finite'), ([0.5, 1.5, -math.inf], 'finite')])
def test_a_bad_excitation_is_described(values: list[float], wrong: str) -> None:
    error = excitation_error(values)
    assert error is not None and wrong in error


def test_a_good_excitation_passes() -> None:
    assert excitation_error([0.5, 1.5]) is None
    assert excitation_error([0.5, 1.5, 7.0]) is None


@pytest.mark.parametrize('values, label', [
    ([0.5, 1.5], 'amplitude,frequency'), ([0.5, 1.5, 3.0], 'amplitude, frequency, phase'),
    # One dimension per value (a common way to name them): their labels, joined.
    ([0.5, 1.5], 'amplitude,frequency'), ([0.5, 1.5], ''), ([0.5, 1.5], ',')])
def test_an_excitation_labelled_as_the_node_reads_it_passes(values: list[float],
                                                            label: str) -> None:
    assert excitation_error(values, label) is None


@pytest.mark.parametrize('values, label', [
    ([1.5, 0.5], 'frequency,amplitude'), ([0.5, 1.5, 3.0], 'amplitude,frequency'),
    ([0.5, 1.5], 'amplitude,omega')])
def test_an_excitation_labelled_otherwise_is_refused(values: list[float], label: str) -> None:
    error = excitation_error(values, label)
    assert error is not None and repr(label) in error
    assert ('amplitude,frequency,phase' if len(values) == 3 else 'amplitude,frequency') in error


def test_external_force_checks_its_value_and_its_stamp() -> None:
    now, timeout, period = 10.0, 0.5, 0.01

    def error(force: float, stamp: float, hold: float = timeout) -> str | None:
        return external_force_error(force, stamp, now=now, timeout=hold, period=period)

    assert error(2.0, now) is None
    assert error(-MAX_FORCE, now - timeout) is None, 'the bounds themselves are allowed'
    assert error(2.0, now + period) is None, 'up to one period ahead'
    assert 'invalid' in str(error(math.nan, now))
    assert 'invalid' in str(error(MAX_FORCE * 1.5, now))
    assert 'older than' in str(error(2.0, now - timeout - 1e-6))
    assert error(2.0, now - 1e6, hold=0.0) is None, 'a zero timeout holds for ever'
    assert 'ahead of simulated time' in str(error(2.0, now + 2 * period))


def test_the_last_reset_queued_is_the_one_a_later_set_meets() -> None:
    queue = CommandQueue()
    assert queue.last_reset() is None
    for command in (Reset((0.0, 0.0, 0.1, 0.0)), Step(), Reset((0.0, 0.0, 0.2, 0.0)), Step()):
        queue.put(command)
    assert queue.last_reset() == Reset((0.0, 0.0, 0.2, 0.0))


def test_the_replies_are_json_objects_with_their_data_and_a_text() -> None:
    t = 0.1 + 0.2                       # not a short decimal: the field keeps every bit
    assert json.loads(reset_reply(3, t)) == {
        'episode': 3, 't': t, 'text': 'episode 3 starts from initial.state at t = 0.3 s'}
    assert json.loads(pause_reply(True, t)) == {'paused': True, 't': t,
                                                'text': 'paused from t = 0.3 s'}
    assert json.loads(pause_reply(False, 2.0))['text'] == 'running from t = 2 s'
    assert json.loads(step_reply(t)) == {'t': t, 'text': 'stepping to t = 0.3 s'}
    assert json.loads(refusal('failed', 'it failed: "NaN"', failure='NaN')) == {
        'refused': 'failed', 'failure': 'NaN', 'text': 'it failed: "NaN"'}

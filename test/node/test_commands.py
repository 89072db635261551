"""The node's typed commands, their queue and the checks of the topics' data, without ROS."""

from __future__ import annotations

import math

from pendimpact_ros.core.params import Params
from pendimpact_ros.node.commands import (
    Command, CommandQueue, Excitation, excitation_error, external_force_error, ExternalForce,
    MAX_FORCE, Pause, Reset, SetParams, Step)
import pytest


def test_the_queue_gives_its_commands_in_arrival_order_once() -> None:
    queue = CommandQueue()
    commands: list[Command] = [Pause(True), SetParams(Params()), Step(),
                               ExternalForce(1.0, 2.0), Step(),
                               Excitation(0.5, 1.0, 0.25), Reset()]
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
    (True, [Pause(True), Reset(), Pause(False)], False),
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

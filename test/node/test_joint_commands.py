"""The checks of joint_commands and the held actuator force, without ROS."""

from __future__ import annotations

import math
from typing import Any

from pendimpact_ros.node.joint_commands import (
    Actuator, check_joint_command, JointCommand, MAX_EFFORT, Refusal, REFUSAL_KINDS)
import pytest

JOINTS = ['main_mass_joint', 'pendulum_joint']
NOW, TIMEOUT, PERIOD = 10.0, 0.5, 0.01
NAN = math.nan


def check(names: list[str], effort: list[float], *, position: list[float] | None = None,
          velocity: list[float] | None = None, stamp: float = NOW,
          timeout: float = TIMEOUT) -> JointCommand | Refusal:
    return check_joint_command(names, position or [], velocity or [], effort, stamp,
                               joints=JOINTS, now=NOW, timeout=timeout, period=PERIOD)


@pytest.mark.parametrize('names, effort, force', [
    (['main_mass_joint'], [2.5], 2.5),
    (['main_mass_joint', 'pendulum_joint'], [-1.0, NAN], -1.0),
    (['pendulum_joint', 'main_mass_joint'], [NAN, 3.0], 3.0),
    (['main_mass_joint'], [NAN], 0.0),          # NaN: not driven
    (['pendulum_joint'], [NAN], 0.0),           # absent: not driven
    ([], [], 0.0),
    (['main_mass_joint'], [], 0.0),             # no effort array at all
    (['main_mass_joint'], [MAX_EFFORT], MAX_EFFORT),
])
def test_the_effort_on_the_main_mass_is_the_actuator_force(names: list[str],
                                                           effort: list[float],
                                                           force: float) -> None:
    assert check(names, effort) == JointCommand(force, NOW)


def test_nan_positions_and_velocities_are_no_command() -> None:
    assert check(['main_mass_joint'], [1.0], position=[NAN], velocity=[NAN]) == \
        JointCommand(1.0, NOW)


@pytest.mark.parametrize('kwargs, kind, says', [
    ({'names': ['main_mass_joint'], 'effort': [1.0, 2.0]}, 'malformed', '2 effort values'),
    ({'names': ['main_mass_joint', 'main_mass_joint'], 'effort': [1.0, 1.0]}, 'malformed',
     'named twice'),
    ({'names': ['wheel_joint'], 'effort': [1.0]}, 'unknown_joint', "'wheel_joint'"),
    ({'names': ['main_mass_joint'], 'effort': [], 'position': [0.1]}, 'position',
     'force-driven'),
    ({'names': ['main_mass_joint'], 'effort': [], 'velocity': [0.0]}, 'velocity',
     'force-driven'),
    ({'names': ['pendulum_joint'], 'effort': [0.5]}, 'passive_joint', 'passive'),
    ({'names': ['main_mass_joint'], 'effort': [math.inf]}, 'effort', 'finite'),
    ({'names': ['main_mass_joint'], 'effort': [-1.5 * MAX_EFFORT]}, 'effort', 'finite'),
    ({'names': ['main_mass_joint'], 'effort': [1.0], 'stamp': NOW - TIMEOUT - 1e-6}, 'stale',
     'older than joint_commands.timeout'),
    ({'names': ['main_mass_joint'], 'effort': [1.0], 'stamp': 1.7e9}, 'future',
     'use_sim_time'),
])
def test_each_bad_command_is_refused_by_its_kind(kwargs: dict[str, Any], kind: str,
                                                 says: str) -> None:
    refusal = check(**kwargs)
    assert isinstance(refusal, Refusal) and refusal.kind == kind and says in refusal.reason
    assert kind in REFUSAL_KINDS


def test_stamps_zero_is_now_and_a_zero_timeout_never_goes_stale() -> None:
    assert check(['main_mass_joint'], [1.0], stamp=0.0) == JointCommand(1.0, NOW)
    assert check(['main_mass_joint'], [1.0], stamp=NOW - TIMEOUT) == \
        JointCommand(1.0, NOW - TIMEOUT), 'the bound itself is fresh'
    assert check(['main_mass_joint'], [1.0], stamp=NOW + PERIOD) == \
        JointCommand(1.0, NOW + PERIOD), 'up to one period ahead'
    assert check(['main_mass_joint'], [1.0], stamp=1.0, timeout=0.0) == JointCommand(1.0, 1.0)


def test_the_actuator_holds_until_its_watchdog() -> None:
    actuator = Actuator()
    assert actuator.force == 0.0 and actuator.deadline(TIMEOUT, 0.0) == math.inf
    assert actuator.describe(TIMEOUT) == 'no joint command yet'
    actuator.command(JointCommand(2.0, 3.0))
    assert actuator.force == 2.0 and actuator.deadline(TIMEOUT, 3.1) == 3.5
    assert actuator.deadline(TIMEOUT, 4.0) == 4.0, 'a deadline passed is now'
    assert actuator.deadline(0.0, 3.1) == math.inf, 'timeout 0: held for ever'
    assert 'held from t = 3 s' in actuator.describe(TIMEOUT)
    actuator.expire(3.5)
    assert actuator.force == 0.0 and actuator.timeouts == 1
    assert actuator.deadline(TIMEOUT, 3.5) == math.inf
    assert 'returned to 0 at t = 3.5 s' in actuator.describe(TIMEOUT)

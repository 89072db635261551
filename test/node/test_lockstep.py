"""Lockstep's bookkeeping: who drives time, and the controller's silence, on made-up times."""

from __future__ import annotations

from pendimpact_ros.node.lockstep import Lockstep, STATES


def test_off_it_never_drives_time_nor_times_out() -> None:
    lockstep = Lockstep(False, wall=0.0)
    assert not lockstep.drives_time and lockstep.state == 'off'
    assert lockstep.check(100.0, timeout=1.0, action='hold') is None
    assert lockstep.warning(100.0) is None


def test_a_silence_holds_once_and_a_command_ends_it() -> None:
    lockstep = Lockstep(True, wall=0.0)
    assert lockstep.drives_time and lockstep.state == 'stepping'
    assert lockstep.check(0.99, timeout=1.0, action='hold') is None
    assert lockstep.check(1.0, timeout=1.0, action='hold') == 'hold'
    assert lockstep.check(5.0, timeout=1.0, action='hold') is None, 'said once'
    assert lockstep.drives_time and lockstep.state == 'holding' and lockstep.timeouts == 1
    assert 'for 5 s' in str(lockstep.warning(5.0)) and 'holding' in str(lockstep.warning(5.0))
    lockstep.heard(5.5)
    assert lockstep.state == 'stepping' and lockstep.warning(6.0) is None
    assert lockstep.check(6.0, timeout=1.0, action='hold') is None, 'counts from the command'


def test_run_hands_time_to_the_wall_clock_until_the_next_command() -> None:
    lockstep = Lockstep(True, wall=0.0)
    assert lockstep.check(2.0, timeout=2.0, action='run') == 'run'
    assert not lockstep.drives_time and lockstep.state == 'running free'
    assert 'running free' in str(lockstep.warning(2.0))
    lockstep.heard(3.0)
    lockstep.stepped()
    assert lockstep.drives_time and lockstep.steps == 1


def test_a_zero_timeout_waits_for_ever() -> None:
    lockstep = Lockstep(True, wall=0.0)
    assert lockstep.check(1e9, timeout=0.0, action='run') is None
    assert lockstep.state in STATES and lockstep.drives_time

"""
Lockstep: simulated time moves only when the controller says so. No rclpy, no clock.

With ``sim.lockstep: true`` each ``joint_commands`` message (or ``~/step`` call) advances
the simulation by exactly one ``sim.publish_rate`` period with that command in force,
and the state at the end of the period is published, stamped k / rate. The steps are
taken in the callbacks that receive them, not in the node's tick, so that a controller
waits one DDS round trip per step and never a tick period; the wall-clock pacing
(:mod:`pendimpact_ros.node.pacing`) is not involved while the controller drives time.

The timeout
    :class:`Lockstep` keeps the wall time of the last command. After
    ``sim.lockstep_timeout`` wall seconds (0: never) without one, the node either holds
    (``sim.lockstep_on_timeout: hold``: it waits on, and /diagnostics says it is held)
    or runs free on the wall clock at ``sim.real_time_factor`` (``run``) until the next
    command, which takes it back to lockstep from the sample it has reached. Either is
    said in /diagnostics (a WARN, with how long the controller has been silent).
"""

from __future__ import annotations

#: The states /diagnostics reports as ``lockstep``.
STATES = ('off', 'stepping', 'holding', 'running free')


class Lockstep:
    """
    Whether the controller drives simulated time, and since when it has been silent.

    Parameters
    ----------
    enabled
        ``sim.lockstep``.
    wall
        Steady wall time now [s]: the silence counts from here until the first command.

    Attributes
    ----------
    steps
        Periods advanced by commands and ``~/step`` calls.
    timeouts
        Silences that reached the timeout.

    """

    def __init__(self, enabled: bool, *, wall: float) -> None:
        self.enabled = enabled
        self._last = wall
        self._timed_out: str | None = None     # the action taken at the timeout
        self.steps = 0
        self.timeouts = 0

    @property
    def drives_time(self) -> bool:
        """Return True while the controller, not the wall clock, moves simulated time."""
        return self.enabled and self._timed_out != 'run'

    @property
    def state(self) -> str:
        """Return one of :data:`STATES`."""
        if not self.enabled:
            return 'off'
        if self._timed_out is None:
            return 'stepping'
        return 'holding' if self._timed_out == 'hold' else 'running free'

    def heard(self, wall: float) -> None:
        """Take note of a command or ``~/step`` at steady wall time ``wall`` [s]."""
        self._last = wall
        self._timed_out = None

    def stepped(self) -> None:
        """Count one period advanced on the controller's word."""
        self.steps += 1

    def check(self, wall: float, *, timeout: float, action: str) -> str | None:
        """
        Return ``action`` (``'hold'`` or ``'run'``) when the silence reaches ``timeout``.

        Called at each tick with the steady wall time ``wall`` [s] and the parameters in
        force; returns the action once per silence, None otherwise (and always when
        lockstep is off or ``timeout`` is 0).
        """
        if not self.enabled or self._timed_out is not None or timeout <= 0.0:
            return None
        if wall - self._last < timeout:
            return None
        self._timed_out = action
        self.timeouts += 1
        return action

    def warning(self, wall: float) -> str | None:
        """Say, for /diagnostics, that the controller has gone silent; None if it has not."""
        if self._timed_out is None:
            return None
        silent = wall - self._last
        what = ('holding until the next' if self._timed_out == 'hold'
                else 'running free on the wall clock until the next')
        return (f'lockstep: no joint command or ~/step for {silent:.3g} s '
                f'(sim.lockstep_timeout): {what}')

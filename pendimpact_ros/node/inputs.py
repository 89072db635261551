"""
What pushes the main mass, and the simulated times at which it changes by itself.

Three inputs change without a message arriving at that moment, each at an exact
simulated time that can fall between samples: the node advances to that time, lets
:class:`Inputs` change, and goes on (``SimNode._run_to``). No rclpy, no simulator: the
node hands in the times and phases.

The excitation phase
    ``excitation`` takes [amplitude N, frequency rad/s] or [amplitude, frequency,
    phase rad]. The excitation's phase theta is integrated (d theta/dt = Omega), which
    keeps the force continuous through a change of frequency; an offset added to theta
    would be a jump of the force, so a third element cannot mean that. It means *when*:
    the new amplitude and frequency take effect the next time theta reaches that phase
    (mod 2 pi), exactly, between samples if need be. With phase 0 or pi the force is
    continuous through a change of amplitude too, since sin theta = 0 there; with any
    phase the switch happens at a known point of the cycle, which is what a measured
    frequency-response sweep wants. Until then the parameters keep their old values
    (they tell what is in force); a later excitation message replaces a waiting switch.

The external force
    ``external_force`` (geometry_msgs/WrenchStamped, force.x [N]) holds for
    ``external_force.timeout`` s of simulated time after its stamp (0 = until the next
    message); then a watchdog sets it back to 0 at exactly that time. The stamp is read
    as simulated time (a controller with ``use_sim_time:=true`` stamps so); a zero stamp
    means "now". A message older than the timeout, or stamped in the future by more
    than one publish period (a wall-clock stamp), is refused.

The actuator
    ``joint_commands``' effort on the main mass, held with a watchdog of its own
    (:class:`~pendimpact_ros.node.joint_commands.Actuator`). The engine's external force
    is the sum of this and the external force.
"""

from __future__ import annotations

import math

from pendimpact_ros.core.params import Params
from pendimpact_ros.node.commands import Excitation, TWO_PI
from pendimpact_ros.node.joint_commands import Actuator

#: The kinds of event :meth:`Inputs.next_event` returns.
EVENT_KINDS = ('switch', 'force', 'joint')


class Inputs:
    """
    The held external force, the actuator and a waiting excitation switch.

    Attributes
    ----------
    external
        ``external_force``'s part of the force [N].
    actuator
        ``joint_commands``' part.
    switch
        The excitation waiting for its phase, or None.
    force_timeouts
        Holds of the external force ended by its watchdog.

    """

    def __init__(self) -> None:
        self.external = 0.0
        self._force_stamp = 0.0         # simulated time the held force counts from
        self._force_held = False
        self.actuator = Actuator()
        self.switch: Excitation | None = None
        self.force_timeouts = 0

    @property
    def force(self) -> float:
        """Return the force [N] on the main mass besides the excitation."""
        return self.external + self.actuator.force

    def hold_force(self, force: float, stamp: float) -> None:
        """Hold the external force ``force`` [N] from simulated time ``stamp`` [s]."""
        self.external = force
        self._force_stamp = stamp
        self._force_held = True

    def next_event(self, params: Params, t: float, *, phase: float,
                   omega: float) -> tuple[float, str]:
        """
        Return the simulated time and kind (of :data:`EVENT_KINDS`) of the next event.

        ``t`` is simulated time now, ``phase`` the excitation's phase theta then and
        ``omega`` its frequency [rad/s]; math.inf if none is due.
        """
        t_joint = self.actuator.deadline(float(params['joint_commands.timeout']), t)
        t_force = math.inf
        timeout = float(params['external_force.timeout'])
        if self._force_held and timeout > 0.0:
            t_force = max(self._force_stamp + timeout, t)
        t_switch = math.inf
        if self.switch is not None:
            assert self.switch.phase is not None
            t_switch = t + (self.switch.phase - phase) % TWO_PI / omega
        t_other, kind = (t_switch, 'switch') if t_switch <= t_force else (t_force, 'force')
        return (t_joint, 'joint') if t_joint < t_other else (t_other, kind)

    def describe(self, joint_timeout: float) -> dict[str, str]:
        """Return the forces in force and the actuator's hold, by name, for /diagnostics."""
        return {'external_force': f'{self.external:g}',
                'joint_commands_effort': f'{self.actuator.force:g}',
                'joint_commands_hold': self.actuator.describe(joint_timeout)}

    def take_switch(self) -> Excitation:
        """Return the waiting switch, now due, and forget it."""
        assert self.switch is not None
        switch, self.switch = self.switch, None
        return switch

    def expire(self, kind: str, t: float) -> None:
        """End the hold of ``kind`` (``'joint'`` or ``'force'``) at simulated time ``t``."""
        if kind == 'joint':
            self.actuator.expire(t)
        else:
            self.external = 0.0
            self._force_held = False
            self.force_timeouts += 1

"""
ros2_control's commands: ``joint_commands`` (sensor_msgs/JointState), checked and held.

ros-controls' topic-based hardware interface (``JointStateTopicSystem``) sends, at each
update of the controller manager, one JointState naming every joint of its
``<ros2_control>`` block, with one value per joint in each array of an interface that
joint commands (position, velocity, effort; an array no joint commands stays empty),
stamped with the controller manager's clock. The rig's only actuated joint is
``main_mass_joint`` and it is force-driven: its ``effort`` [N] is an actuator force on
the main mass, added to the harmonic excitation and to ``external_force``.

What a message may say
    A NaN, or a joint the message leaves out, is "not driven": the actuator exerts 0.
    Refused, each counted by its kind (:data:`REFUSAL_KINDS`): arrays whose lengths do
    not match the names, or a name given twice (``malformed``); a name that is no joint
    of the mechanism (``unknown_joint``); a position or velocity that is not NaN
    (``position``, ``velocity``: the rig is force-driven); an effort on the absorber's
    passive joint (``passive_joint``); an effort that is not a finite number within the
    bounds of ``excitation.amplitude`` (``effort``); a stamp older than
    ``joint_commands.timeout`` (``stale``) or ahead of simulated time by more than one
    publish period (``future``: a wall-clock stamp; run the controller manager with
    ``use_sim_time:=true`` or leave the stamp 0, which means "now").

Holding
    An accepted command holds until the next one; :class:`Actuator` keeps it and says
    when its watchdog (``joint_commands.timeout`` of simulated time after the stamp, 0 =
    never) returns the force to 0. No rclpy: the node hands in the message's fields.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Sequence

from pendimpact_ros.core.geometry import MAIN_MASS_JOINT
from pendimpact_ros.core.param_specs import SPEC_BY_NAME

#: The kinds of refused joint commands, each counted in /diagnostics as
#: ``refused_joint_commands_by_KIND``.
REFUSAL_KINDS = ('malformed', 'unknown_joint', 'position', 'velocity', 'passive_joint',
                 'effort', 'stale', 'future')
#: Largest actuator force accepted [N]: the bound of excitation.amplitude.
MAX_EFFORT = float(SPEC_BY_NAME['excitation.amplitude'].high or math.inf)


@dataclasses.dataclass(frozen=True)
class JointCommand:
    """An accepted ``joint_commands`` message: actuator force [N], held from ``stamp`` [s]."""

    effort: float
    stamp: float


@dataclasses.dataclass(frozen=True)
class Refusal:
    """Why a ``joint_commands`` message was refused: a kind of REFUSAL_KINDS and a reason."""

    kind: str
    reason: str


def check_joint_command(names: Sequence[str], position: Sequence[float],
                        velocity: Sequence[float], effort: Sequence[float], stamp: float, *,
                        joints: Sequence[str], now: float, timeout: float, period: float
                        ) -> JointCommand | Refusal:
    """
    Return the command a JointState's fields give, or why it is refused.

    Parameters
    ----------
    names, position, velocity, effort
        The message's arrays; each value array is empty or as long as ``names``.
    stamp
        The header stamp [s]; 0 means now.
    joints
        The mechanism's moving joints (``geometry.joint_names``); the first,
        ``main_mass_joint``, is the actuated one.
    now
        Simulated time [s].
    timeout
        ``joint_commands.timeout`` [s] (0: a command never goes stale).
    period
        One publish period [s]: how far ahead of simulated time a stamp may be.

    """
    count = len(names)
    for field, values in (('position', position), ('velocity', velocity), ('effort', effort)):
        if len(values) not in (0, count):
            return Refusal('malformed', f'{len(values)} {field} values for {count} names: '
                           'give one per name, or none')
    if len(set(names)) != count:
        return Refusal('malformed', f'a joint is named twice in {list(names)}')
    unknown = [name for name in names if name not in joints]
    if unknown:
        return Refusal('unknown_joint', f'no joint {unknown[0]!r} in this mechanism: its '
                       f'joints are {", ".join(joints)}, and {MAIN_MASS_JOINT} is the '
                       'actuated one')
    for field, values in (('position', position), ('velocity', velocity)):
        driven = [name for name, value in zip(names, values) if not math.isnan(value)]
        if driven:
            return Refusal(field, f'{driven[0]}: {field} commands are refused: the rig is '
                           f'force-driven; command effort [N] on {MAIN_MASS_JOINT} '
                           f'(leave {field} empty or NaN)')
    force = 0.0
    for name, value in zip(names, effort):
        if math.isnan(value):
            continue                # not driven
        if name != MAIN_MASS_JOINT:
            return Refusal('passive_joint', f'{name} is passive (the absorber moves only by '
                           f'its dynamics): only {MAIN_MASS_JOINT} takes an effort')
        if not math.isfinite(value) or abs(value) > MAX_EFFORT:
            return Refusal('effort', f'{name}: effort = {value!r} is invalid: allowed is a '
                           f'finite number of N in [-{MAX_EFFORT:g}, {MAX_EFFORT:g}], or NaN')
        force = float(value)
    if stamp == 0.0:
        stamp = now
    if timeout > 0.0 and stamp + timeout < now:
        return Refusal('stale', f'the message is stamped {stamp:.6f} s, older than '
                       f'joint_commands.timeout = {timeout:g} s at simulated time {now:.6f} s')
    if stamp > now + period:
        return Refusal('future', f'the message is stamped {stamp:.6f} s, ahead of simulated '
                       f'time {now:.6f} s: stamp with simulated time (use_sim_time:=true) or '
                       'leave the stamp 0')
    return JointCommand(force, stamp)


class Actuator:
    """
    The actuator force on the main mass: the last joint command, until its watchdog.

    Attributes
    ----------
    force
        Force in force now [N].
    timeouts
        Commands the watchdog ended.
    timed_out_at
        Simulated time [s] of the last timeout, or None.

    """

    def __init__(self) -> None:
        self.force = 0.0
        self._stamp = 0.0
        self._held = False
        self.timeouts = 0
        self.timed_out_at: float | None = None

    def command(self, command: JointCommand) -> None:
        """Hold ``command`` from its stamp on."""
        self.force = command.effort
        self._stamp = command.stamp
        self._held = True
        self.timed_out_at = None

    def deadline(self, timeout: float, now: float) -> float:
        """Return the simulated time [s] the watchdog ends the held command at (inf: never)."""
        if not self._held or timeout <= 0.0:
            return math.inf
        return max(self._stamp + timeout, now)

    def expire(self, t: float) -> None:
        """End the held command at simulated time ``t`` [s]: the force returns to 0."""
        self.force = 0.0
        self._held = False
        self.timeouts += 1
        self.timed_out_at = t

    def describe(self, timeout: float) -> str:
        """Say, for /diagnostics, what holds the force."""
        if self._held:
            hold = 'until the next' if timeout <= 0.0 else f'for {timeout:g} s after its stamp'
            return f'held from t = {self._stamp:.9g} s {hold}'
        if self.timed_out_at is not None:
            return (f'returned to 0 at t = {self.timed_out_at:.9g} s: no joint command for '
                    f'joint_commands.timeout = {timeout:g} s')
        return 'no joint command yet'

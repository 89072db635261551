"""
The commands the node takes, as typed values: the callbacks queue them, the tick applies.

Subscription and service callbacks only check their input and put a command in the
:class:`CommandQueue`; the node's tick takes the queue, in arrival order, and applies it
at a step boundary before it advances, so that all mutation of the simulation happens in
one place and at the simulated time at which the command arrived (simulated time does
not move between ticks). The checks of the topics' data are here too, so that they can
be tested without ROS, and the replies of the services: JSON objects whose fields carry
the data, so that a client reads fields rather than parsing prose (docs/node.md). No
rclpy.
"""

from __future__ import annotations

import dataclasses
import json
import math
from typing import Any, Callable, Sequence

from pendimpact_ros.core.param_specs import SPEC_BY_NAME
from pendimpact_ros.core.params import Params
from pendimpact_ros.core.topics import excitation_label_error
from pendimpact_ros.node.joint_commands import JointCommand

TWO_PI = 2.0 * math.pi
#: Largest external force accepted [N]: the bound of excitation.amplitude.
MAX_FORCE = float(SPEC_BY_NAME['excitation.amplitude'].high or math.inf)


@dataclasses.dataclass(frozen=True)
class SetParams:
    """An accepted parameter set: the complete parameters from now on."""

    params: Params


@dataclasses.dataclass(frozen=True)
class Excitation:
    """
    An ``excitation`` command: amplitude [N] and frequency [rad/s].

    With a ``phase`` [rad, in [0, 2 pi)] they take effect when the excitation's phase
    next reaches it; applying the command makes it the waiting switch, replacing any
    other. Without one they take effect at once: they were set as parameters when the
    command arrived (a :class:`SetParams` queued before it), so applying it only drops a
    waiting switch.
    """

    amplitude: float
    frequency: float
    phase: float | None = None


@dataclasses.dataclass(frozen=True)
class ExternalForce:
    """An ``external_force`` command: force [N] on the main mass, held from ``stamp`` [s]."""

    force: float
    stamp: float


@dataclasses.dataclass(frozen=True)
class Reset:
    """
    ``~/reset``: the mechanism back to ``initial.state``, excitation phase 0.

    ``state`` is that initial state (x, dx/dt, s, ds/dt), as accepted when the reset
    was asked for: what a parameter set queued after it will meet.
    """

    state: tuple[float, ...]


@dataclasses.dataclass(frozen=True)
class Pause:
    """``~/pause``: pause (True) or resume (False)."""

    paused: bool


@dataclasses.dataclass(frozen=True)
class Step:
    """``~/step``: while paused, advance one sample period."""


#: A ``joint_commands`` message accepted (:mod:`pendimpact_ros.node.joint_commands`) is
#: queued as a :class:`~pendimpact_ros.node.joint_commands.JointCommand`, except in
#: lockstep, where it is applied and stepped at once.
Command = SetParams | Excitation | ExternalForce | JointCommand | Reset | Pause | Step


class CommandQueue:
    """
    The commands received since the last tick, in arrival order.

    ``on_put`` is called after each command queued (the node wakes its timing thread).
    The queue is not locked: the node holds its state lock around every use.
    """

    def __init__(self, on_put: Callable[[], None] | None = None) -> None:
        self._commands: list[Command] = []
        self._on_put = on_put

    def put(self, command: Command) -> None:
        """Queue ``command`` for the next tick."""
        self._commands.append(command)
        if self._on_put is not None:
            self._on_put()

    def take(self) -> list[Command]:
        """Return every queued command, oldest first, and empty the queue."""
        commands, self._commands = self._commands, []
        return commands

    def count(self, kind: type) -> int:
        """Return how many commands of ``kind`` are queued."""
        return sum(1 for command in self._commands if isinstance(command, kind))

    def last_reset(self) -> Reset | None:
        """Return the last reset queued, or None."""
        for command in reversed(self._commands):
            if isinstance(command, Reset):
                return command
        return None

    def paused_after(self, paused: bool) -> bool:
        """Return whether the node will be paused once the queue is applied."""
        for command in self._commands:
            if isinstance(command, Pause):
                paused = command.paused
        return paused

    def __len__(self) -> int:
        return len(self._commands)


def excitation_error(values: Sequence[float], label: str = '') -> str | None:
    """
    Say what is wrong with an ``excitation`` command's data, or None.

    ``label``: the names its layout gives the values (the labels of its dimensions,
    comma-separated; empty: unlabelled), which must be those the node reads them as.
    """
    if len(values) not in (2, 3):
        return (f'expected [amplitude N, frequency rad/s] or [amplitude, frequency, '
                f'phase rad], got {len(values)} values')
    if not all(math.isfinite(v) for v in values):
        return f'every value must be finite, got {list(values)}'
    return excitation_label_error(label, len(values))


def external_force_error(force: float, stamp: float, *, now: float, timeout: float,
                         period: float) -> str | None:
    """
    Say what is wrong with an ``external_force`` command, or None.

    ``force`` [N]; ``stamp``, ``now`` [s of simulated time]; ``timeout`` [s]: how long
    a force holds (0: for ever); ``period`` [s]: one sample period, how far ahead of
    simulated time a stamp may be.
    """
    if not math.isfinite(force) or abs(force) > MAX_FORCE:
        return (f'force.x = {force!r} is invalid: allowed is a finite number of N in '
                f'[-{MAX_FORCE:g}, {MAX_FORCE:g}]')
    if timeout > 0.0 and stamp + timeout < now:
        return (f'the message is stamped {stamp:.6f} s, older than '
                f'external_force.timeout = {timeout:g} s at simulated time {now:.6f} s')
    if stamp > now + period:
        return (f'the message is stamped {stamp:.6f} s, ahead of simulated time '
                f'{now:.6f} s: stamp with simulated time (use_sim_time:=true) or '
                'leave the stamp 0')
    return None


# -- the replies of the services ----------------------------------------------------------

def reply(text: str, **fields: Any) -> str:
    """
    Return a service reply's message: a JSON object of ``fields`` and ``text``.

    std_srvs' Trigger and SetBool have only ``success`` and ``message``, so the message
    carries the data, each item under its name; ``text`` says it in words, for a person
    reading ``ros2 service call``.
    """
    return json.dumps({**fields, 'text': text})


def reset_reply(episode: int, t: float) -> str:
    """Return the reply of ``~/reset``: the episode it starts, at simulated time ``t`` [s]."""
    return reply(f'episode {episode} starts from initial.state at t = {t:.9g} s',
                 episode=episode, t=t)


def pause_reply(paused: bool, t: float) -> str:
    """Return the reply of ``~/pause``: paused or running from simulated time ``t`` [s]."""
    return reply(f'{"paused" if paused else "running"} from t = {t:.9g} s', paused=paused, t=t)


def step_reply(t: float) -> str:
    """Return the reply of ``~/step``: the simulated time [s] it steps to."""
    return reply(f'stepping to t = {t:.9g} s', t=t)


def refusal(refused: str, text: str, **fields: Any) -> str:
    """Return the reply of a refused call: why, as a word (``refused``) and in words."""
    return reply(text, refused=refused, **fields)


def step_refusal(*, paused: bool, failure: str | None, steps: int, most: int) -> str | None:
    """
    Return the reply refusing a ``~/step`` call, or None if it can be taken.

    ``paused``: paused once what is queued is applied (or in lockstep, where a step needs
    no pause); ``failure``: why the simulation stopped, unless a reset is queued;
    ``steps`` queued already, of at most ``most`` (each tick takes all of them at once).
    """
    if not paused:
        return refusal('not_paused', 'not paused: call ~/pause with data: true first')
    if failure is not None:
        return refusal('failed', f'the simulation failed ({failure}): call ~/reset',
                       failure=failure)
    if steps >= most:
        return refusal('busy', f'{steps} steps are queued already, the most the node takes '
                       'before a tick: call again after their replies', queued=steps)
    return None

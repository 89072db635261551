"""
Replay a recorded run through the engine and say whether the record is what it produces.

A run of the node is the engine advanced to a sequence of simulated times, with inputs
changed between two of them: parameter sets, external forces (held, then ended by a
watchdog), actuator efforts, resets. :func:`replay` does the same from plain records
(:class:`~pendimpact_ros.core.replay_inputs.LogInputs`, read from a log by
:mod:`pendimpact_ros.recording.replay_log`) and compares the samples and impacts it
produces with those recorded (:class:`~pendimpact_ros.core.replay_inputs.Recorded`).
The engine stops its integration at every time it is advanced to, so a replay advances
to the same times (the node records them) and, given the same inputs at the same times,
reproduces the run bit for bit.

What happens when, as the node does it (:mod:`pendimpact_ros.node.sim_node`):

* a command takes effect at the simulated time it was received at, or after the
  ``~/step`` calls queued before it; the node records it with that time, so here it
  applies before the engine advances past the time it is stamped with [ns];
* a parameter set (from ``ros2 param set``, from the ``excitation`` topic, or from an
  excitation switch at a phase) takes effect at the exact time recorded with it;
* an external force is checked as the node checks it (the check is passed in, it is
  the node's rule) and holds until ``external_force.timeout`` after its stamp, when the
  force returns to 0 at exactly that time (the engine was advanced to it);
* ``~/reset`` puts the mechanism back to ``initial.state``; ``~/pause`` and ``~/step``
  change only when the engine is advanced, which the recorded times already say.

No ROS, no MCAP: numpy and the core.
"""

from __future__ import annotations

import collections
import dataclasses
import math
from typing import Callable

import numpy as np
import numpy.typing as npt

from pendimpact_ros.core import records as R
from pendimpact_ros.core.errors import ConfigError, IntegrationError
from pendimpact_ros.core.records import to_nanoseconds, to_nanoseconds_array
from pendimpact_ros.core.replay_inputs import (
    Command, DRIVEN_JOINT, ExternalForce, JointCommand, LogInputs, Recorded, Reset)
from pendimpact_ros.core.simulator import Simulator
from pendimpact_ros.core.topics import JOINT_STATE_COLUMNS

FloatArray = npt.NDArray[np.float64]


@dataclasses.dataclass(frozen=True)
class Parting:
    """Where the log and the model first part: time [s] and what differs."""

    t: float
    what: str


@dataclasses.dataclass(frozen=True)
class Comparison:
    """
    The result of :func:`replay`.

    ``largest``: per joint, the largest difference [m, rad; m/s, rad/s; N, N m] of each
    of :data:`QUANTITIES` over the samples compared; ``samples`` and ``impacts``: how
    many were compared; ``end``: the last sample time compared [s]; ``parting``: the
    first difference beyond the tolerance, or None: the log is what the model produces.
    """

    largest: dict[str, dict[str, float]]
    samples: int
    impacts: int
    end: float
    parting: Parting | None


#: What is compared of each joint, in the order of JOINT_STATE_COLUMNS' columns.
QUANTITIES = ('position', 'velocity', 'effort')

#: The node's check of an external force: (force [N], stamp [s], now [s], timeout [s],
#: period [s]) -> why it is refused, or None.
ForceCheck = Callable[..., 'str | None']


class _Inputs:
    """The inputs of the engine as the node keeps them: forces held and watchdogs."""

    def __init__(self, sim: Simulator, check_force: ForceCheck | None) -> None:
        self.sim = sim
        self.check_force = check_force
        self.force = 0.0
        self.force_stamp = 0.0
        self.force_held = False
        self.actuator = 0.0
        self.actuator_stamp = 0.0
        self.actuator_held = False
        self.driven = False         # the log has actuator efforts: force is a sum

    def apply(self, command: Command) -> None:
        sim = self.sim
        now = sim.t
        if isinstance(command, Reset):
            sim.reset()
        elif isinstance(command, ExternalForce):
            stamp = command.stamp if command.stamp != 0.0 else now
            timeout = float(sim.params['external_force.timeout'])
            if self.check_force is not None and self.check_force(
                    command.force, stamp, now=now, timeout=timeout,
                    period=1.0 / float(sim.params['sim.publish_rate'])) is not None:
                return
            self.force, self.force_stamp, self.force_held = command.force, stamp, True
            self._set_force()
        else:
            effort = _actuator_effort(command)
            if effort is None:
                return
            self.driven = True
            stamp = command.stamp if command.stamp != 0.0 else now
            self.actuator, self.actuator_stamp, self.actuator_held = effort, stamp, True
            self._set_force()

    def watchdogs(self, before: float, t: float) -> None:
        """End the holds whose time came at ``t``, the engine advanced from ``before``."""
        timeout = float(self.sim.params['external_force.timeout'])
        if self.force_held and timeout > 0.0 and max(self.force_stamp + timeout,
                                                     before) <= t:
            self.force, self.force_held = 0.0, False
            self._set_force()
        timeout = float(self.sim.params.to_flat().get('joint_commands.timeout', 0.0))
        if self.actuator_held and timeout > 0.0 and max(self.actuator_stamp + timeout,
                                                        before) <= t:
            self.actuator, self.actuator_held = 0.0, False
            self._set_force()

    def _set_force(self) -> None:
        self.sim.set_external_force(self.force + self.actuator if self.driven else self.force)


def _actuator_effort(command: JointCommand) -> float | None:
    """Return the actuator force a joint command asks for, or None if it is refused."""
    effort = 0.0
    for i, name in enumerate(command.names):
        if name != DRIVEN_JOINT:
            return None
        for values in (command.position, command.velocity):
            if i < len(values) and math.isfinite(values[i]):
                return None
        if i < len(command.effort) and not math.isnan(command.effort[i]):
            if not math.isfinite(command.effort[i]):
                return None
            effort = float(command.effort[i])
    return effort


def replay(inputs: LogInputs, recorded: Recorded, *, tolerance: float,
           check_force: ForceCheck | None = None) -> Comparison:
    """
    Run the engine through ``inputs`` and compare what it produces with ``recorded``.

    Parameters
    ----------
    inputs
        The run's parameters, advance times and inputs.
    recorded
        The samples and impacts to check, up to where the record ends.
    tolerance
        Largest difference accepted in any value [the value's unit].
    check_force
        The node's check of an external force (``node.commands.external_force_error``);
        None accepts every force.

    Raises
    ------
    ConfigError
        If the inputs cannot drive the engine (a sample rate or parameters it refuses).

    """
    if not (math.isfinite(tolerance) and tolerance >= 0.0):
        raise ConfigError(f'tolerance {tolerance!r} is invalid: allowed is a finite '
                          'number >= 0')
    produced, events = _run(inputs, recorded, check_force)
    return _compare(produced, events, recorded, tolerance)


def _run(inputs: LogInputs, recorded: Recorded,
         check_force: ForceCheck | None) -> tuple[FloatArray, FloatArray]:
    sim = Simulator(inputs.params, sample_rate=inputs.sample_rate)
    held = _Inputs(sim, check_force)
    sets = collections.deque(sorted(inputs.parameter_sets, key=lambda s: s.applied))
    commands = collections.deque(inputs.commands)
    last = int(recorded.t_ns[-1]) if len(recorded.t_ns) else -1
    samples: list[FloatArray] = []
    impacts: list[FloatArray] = []
    failed = False
    for t in inputs.advances:
        now = sim.t
        if to_nanoseconds(now) > last:
            break       # past the end of the record
        while sets and sets[0].applied <= now:
            try:
                sim.set_params(sets.popleft().params)
            except ConfigError:
                pass    # the node could not apply it either and kept what was in force
        while commands and commands[0].t_ns <= to_nanoseconds(now):
            command = commands.popleft()
            held.apply(command)
            if isinstance(command, Reset):
                failed = False
        if failed or t < now:
            continue
        try:
            output = sim.advance_to(t)
        except IntegrationError as exc:
            output, failed = exc.output, True
        samples.append(output.samples.data)
        impacts.append(output.impacts.data)
        held.watchdogs(now, sim.t)
    return (np.concatenate(samples) if samples else np.empty((0, R.NS)),
            np.concatenate(impacts) if impacts else np.empty((0, R.NE)))


def _compare(samples: FloatArray, impacts: FloatArray, recorded: Recorded,
             tolerance: float) -> Comparison:
    last = int(recorded.t_ns[-1]) if len(recorded.t_ns) else -1
    t_ns = to_nanoseconds_array(samples[:, R.S_T])
    keep = t_ns <= last
    samples, t_ns = samples[keep], t_ns[keep]
    joints = recorded.joints
    columns = [c for joint in JOINT_STATE_COLUMNS[:len(joints)] for c in joint]
    partings: list[Parting] = []

    # Samples: the same times, then the same values.
    common, mine, theirs = np.intersect1d(t_ns, recorded.t_ns, assume_unique=True,
                                          return_indices=True)
    only_model = np.setdiff1d(t_ns, recorded.t_ns)
    only_log = np.setdiff1d(recorded.t_ns, t_ns)
    if len(only_model):
        partings.append(Parting(int(only_model[0]) / R.NS_PER_S,
                                'the model has a sample the log lacks'))
    if len(only_log):
        partings.append(Parting(int(only_log[0]) / R.NS_PER_S,
                                'the log has a sample the model does not produce'))
    model = samples[mine][:, columns]
    log = recorded.values[theirs][:, :len(columns)]
    diff = _differences(model, log)
    largest = {
        name: {q: float(diff[:, 3 * j + i].max()) if len(diff) else 0.0
               for i, q in enumerate(QUANTITIES)}
        for j, name in enumerate(joints)}
    bad = np.flatnonzero((diff > tolerance).any(axis=1)) if len(diff) else np.zeros(0, int)
    if len(bad):
        row = int(bad[0])
        col = int(np.argmax(diff[row]))
        joint, quantity = joints[col // 3], QUANTITIES[col % 3]
        partings.append(Parting(
            int(common[row]) / R.NS_PER_S,
            f'{joint} {quantity}: log {log[row, col]!r}, model {model[row, col]!r}'))

    # Impacts: the same sequence up to the end of the record.
    end = last / R.NS_PER_S
    mine_e = impacts[to_nanoseconds_array(impacts[:, R.E_T]) <= last][:, :R.MESSAGE_FIELDS]
    theirs_e = recorded.impacts[to_nanoseconds_array(recorded.impacts[:, 0]) <= last] \
        if len(recorded.impacts) else np.empty((0, R.MESSAGE_FIELDS))
    n = min(len(mine_e), len(theirs_e))
    if n:
        d = _differences(mine_e[:n], theirs_e[:n])
        wrong = np.flatnonzero((d > tolerance).any(axis=1))
        if len(wrong):
            i = int(wrong[0])
            partings.append(Parting(float(min(mine_e[i, 0], theirs_e[i, 0])),
                                    f'impact {i + 1}: log {list(theirs_e[i])}, '
                                    f'model {list(mine_e[i])}'))
    if len(mine_e) != len(theirs_e):
        extra = mine_e[n] if len(mine_e) > n else theirs_e[n]
        partings.append(Parting(float(extra[0]), f'{len(theirs_e)} impacts in the log, '
                                f'{len(mine_e)} from the model'))
    parting = min(partings, key=lambda p: p.t) if partings else None
    return Comparison(largest=largest, samples=len(common), impacts=n, end=end,
                      parting=parting)


def _differences(model: FloatArray, log: FloatArray) -> FloatArray:
    """Return |model - log|: 0 where both are NaN (a value neither has), inf where one is."""
    diff: FloatArray = np.abs(model - log)
    return np.where(np.isnan(model) & np.isnan(log), 0.0,
                    np.where(np.isnan(diff), np.inf, diff))

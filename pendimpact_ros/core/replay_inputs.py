"""
The plain records a replay takes: a run's inputs and what its log holds (docs/replay.md).

Read from a log by :mod:`pendimpact_ros.recording.replay_log`, replayed by
:mod:`pendimpact_ros.core.replay`. No numba: the log reader loads this without the engine.
"""

from __future__ import annotations

import dataclasses
from typing import Sequence

import numpy as np
import numpy.typing as npt

from pendimpact_ros.core.params import Params

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

#: The joint an actuator effort (``joint_commands``) drives.
DRIVEN_JOINT = 'main_mass_joint'


@dataclasses.dataclass(frozen=True)
class ParameterSet:
    """Parameters in force from simulated time ``applied`` [s] on (exact)."""

    applied: float
    params: Params


@dataclasses.dataclass(frozen=True)
class ExternalForce:
    """An ``external_force`` command received at ``t_ns``: ``force`` [N], ``stamp`` [s]."""

    t_ns: int
    force: float
    stamp: float


@dataclasses.dataclass(frozen=True)
class JointCommand:
    """
    A ``joint_commands`` message received at ``t_ns``: names and values per joint.

    ``effort`` on :data:`DRIVEN_JOINT` is an actuator force [N] added to the external
    force; NaN or absent: not driven (0). Any other joint, or a finite position or
    velocity, refuses the whole message, as the node does.
    """

    t_ns: int
    names: tuple[str, ...]
    position: tuple[float, ...]
    velocity: tuple[float, ...]
    effort: tuple[float, ...]
    stamp: float


@dataclasses.dataclass(frozen=True)
class Reset:
    """A ``~/reset`` call received at ``t_ns``."""

    t_ns: int


Command = ExternalForce | JointCommand | Reset


@dataclasses.dataclass(frozen=True)
class LogInputs:
    """
    What a replay needs of a run.

    Attributes
    ----------
    params
        The parameters the run started with.
    sample_rate
        Samples per simulated second [Hz].
    advances
        The times [s] the engine was advanced to, in order (exact).
    parameter_sets
        Parameter sets that came into force later, in time order.
    commands
        The commands received, in the order received.

    """

    params: Params
    sample_rate: float
    advances: Sequence[float]
    parameter_sets: Sequence[ParameterSet] = ()
    commands: Sequence[Command] = ()


@dataclasses.dataclass(frozen=True)
class Recorded:
    """
    The state and impacts a log holds.

    ``t_ns``: shape (n,), the sample times [ns]; ``values``: shape (n, 3 * joints), per
    joint its position, velocity and effort (joint_states' layout); ``joints``: the
    joint names; ``impacts``: shape (m, records.MESSAGE_FIELDS), the ``impacts``
    messages' values in order.
    """

    t_ns: IntArray
    values: FloatArray
    joints: tuple[str, ...]
    impacts: FloatArray

"""
Poincare sections of one run: the impact map and the stroboscopic section.

The impact map puts every impact at (excitation phase, contact-point speed): a periodic
motion with k impacts per period is k points, a chaotic one a cloud with structure.
The stroboscopic section puts the state at every excitation phase 0 at (x, dx/dt): a
period-p motion is p points, a quasi-periodic one a closed curve.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import numpy.typing as npt
from pendimpact_ros.core.params import Params
from pendimpact_ros.core.simulator import Simulator

FloatArray = npt.NDArray[np.float64]


@dataclasses.dataclass(frozen=True)
class Sections:
    """
    The points of both sections of a run from phase 0.

    Attributes
    ----------
    impact_times, impact_phases, impact_speeds
        Time [s], excitation phase [rad, 0..2 pi) and contact-point speed before the
        impact [m/s] of every impact.
    strobe_times, strobe : shape (n,), (n, 4)
        The whole excitation periods k T and the state there.

    """

    impact_times: FloatArray
    impact_phases: FloatArray
    impact_speeds: FloatArray
    strobe_times: FloatArray
    strobe: FloatArray


def run_sections(params: Params, duration: float) -> Sections:
    """Simulate ``params`` from ``initial.state`` for ``duration`` s and take the sections."""
    T = params.excitation_period
    sim = Simulator(params, sample_rate=1.0 / T)
    output = sim.advance_to(duration)
    samples = output.samples
    impacts = output.impacts
    return Sections(
        impact_times=impacts.t.copy(),
        impact_phases=np.mod(impacts.t, T) * (2.0 * math.pi / T),
        impact_speeds=np.abs(impacts.v_before),
        strobe_times=samples.t.copy(),
        strobe=samples.data[:, [1, 2, 4, 5]].copy())

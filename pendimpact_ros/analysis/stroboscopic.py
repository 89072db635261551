"""
Stroboscopic samples (the state at excitation phase 0) and the period they repeat with.

An attractor of period p repeats its stroboscopic samples every p excitation periods;
a quasi-periodic or chaotic one (or a transient too slow for the run) never does, and
gets period 0.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from pendimpact_ros.core.simulator import Simulator

FloatArray = npt.NDArray[np.float64]

#: The longest period looked for [excitation periods].
MAX_PERIOD = 16

#: Two stroboscopic samples are the same point when every coordinate agrees to this
#: fraction of that coordinate's size on the attractor (plus :data:`FLOOR`).
PERIOD_RTOL = 1e-6
FLOOR = 1e-9


def samples(sim: Simulator, count: int) -> FloatArray:
    """
    Advance ``count`` excitation periods and return the state after each, shape (count, 4).

    The simulator must be at phase 0 (a fresh or reset one, or after whole periods).
    """
    period = 2.0 * np.pi / sim.excitation[1]
    out = np.empty((count, 4))
    t0 = sim.t
    for k in range(count):
        sim.advance_to(t0 + (k + 1) * period)
        out[k] = sim.state
    return out


def tolerance(states: FloatArray, rtol: float = PERIOD_RTOL) -> FloatArray:
    """Return the per-coordinate tolerance for samples ``states`` (n, 4), shape (4,)."""
    scale = np.max(np.abs(states), axis=0) if len(states) else np.zeros(4)
    return np.asarray(rtol * scale + FLOOR, dtype=float)


def detect_period(states: npt.ArrayLike, max_period: int = MAX_PERIOD,
                  rtol: float = PERIOD_RTOL) -> int:
    """
    Return the smallest p <= max_period with z[k + p] == z[k] for every k, or 0.

    Parameters
    ----------
    states : shape (n, 4)
        Consecutive stroboscopic samples; p is looked for up to n - 1 (at least one
        pair to compare), so n = 20 samples tell periods up to 16 by 4 pairs or more.
    max_period
        The longest period looked for.
    rtol
        See :data:`PERIOD_RTOL`.

    """
    z = np.asarray(states, dtype=float)
    n = len(z)
    tol = tolerance(z, rtol)
    for p in range(1, min(max_period, n - 1) + 1):
        if np.all(np.abs(z[p:] - z[:-p]) <= tol):
            return p
    return 0


def cycle(states: npt.ArrayLike, period: int) -> FloatArray:
    """
    Return the last ``period`` samples, starting at the one with the smallest x.

    The same periodic attractor gives the same cycle whichever sample a run ended on.
    """
    z = np.asarray(states, dtype=float)[-period:]
    first = int(np.argmin(z[:, 0]))
    return np.roll(z, -first, axis=0)

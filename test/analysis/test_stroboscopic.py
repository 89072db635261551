"""The period of stroboscopic samples."""

from __future__ import annotations

from helpers.files import CONFIG
import numpy as np
from pendimpact_ros.analysis import stroboscopic as strobo
from pendimpact_ros.core.params import load


def test_periods_of_sequences() -> None:
    rng = np.random.default_rng(3)
    cycle = rng.standard_normal((3, 4))
    assert strobo.detect_period(np.tile(cycle, (7, 1)), 1.5) == 3
    assert strobo.detect_period(rng.standard_normal((20, 4)), 1.5) == 0
    noisy = np.tile(cycle, (7, 1)) * (1.0 + 1e-7 * rng.standard_normal((21, 4)))
    assert strobo.detect_period(noisy, 1.5) == 3


def test_a_coordinate_near_zero_at_phase_0_does_not_hide_the_period() -> None:
    # At resonance the bare structure passes phase 0 at its turning point: dx/dt is
    # 0 there to the integration error, which a tolerance relative to |dx/dt| alone
    # would not allow.
    params = load(CONFIG / 'bare.yaml')
    ending = strobo.settle(params, [0.0, 0.0, 0.0, 0.0], 300, 20)
    assert np.max(np.abs(ending.strobe[:, 1])) < 1e-6
    assert ending.period == 1 and ending.impacts_per_period == 0.0
    assert ending.strobe.shape == (20, 4) and np.all(ending.state == ending.strobe[-1])

"""Poincare sections of a run: what the impact map and the stroboscopic section show."""

from __future__ import annotations

import math

from helpers.files import CONFIG
import numpy as np
from pendimpact_ros.analysis.sections import run_sections
from pendimpact_ros.core.params import load
from pendimpact_ros.core.simulator import run


def test_a_symmetric_period_1_motion_is_four_points_half_a_period_apart() -> None:
    # The paper's classical case hits each wall twice per period; its motion is its own
    # mirror image, so every impact on one wall has a twin on the other, pi later.
    params = load(CONFIG / 'paper_classical.yaml')
    T = params.excitation_period
    sections = run_sections(params, 300 * T)
    assert len(sections.impact_times) == run(params, 300 * T).impacts
    late = sections.impact_times > 250 * T
    phases = np.round(sections.impact_phases[late], 6)
    clusters = np.unique(phases)
    speeds = np.unique(np.round(sections.impact_speeds[late], 6))
    assert len(clusters) == 4 and len(speeds) == 2
    twins = np.mod(clusters + math.pi, 2 * math.pi)
    assert np.allclose(np.sort(twins), clusters, atol=1e-5)
    # The stroboscopic section: one state at every whole period, all the same at the end.
    assert np.allclose(sections.strobe_times, np.arange(301) * T, rtol=1e-12, atol=1e-9)
    assert np.ptp(sections.strobe[-20:], axis=0).max() < 1e-7

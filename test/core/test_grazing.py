"""
A graze in the engine: the pendulum reaches a stop and would turn back inside one step.

A nearly massless pendulum (mu = 1e-12) on a structure at rest swings from the middle of
the double stop with amplitude A = alpha + delta, just beyond the stop at -alpha. Its
motion is the nonlinear pendulum's, in closed form with elliptic integrals: with
k = sin(A / 2), m = k^2 and sin(phi / 2) = k sin(psi), omega t = F(psi | m). Without the
stop, phi would stay below -alpha only from t_hit to t_out = 2 t_turn - t_hit around the
turning point t_turn = K(m) / omega, a window of a few hundredths of a second. With
fixed steps placed so that this window lies inside one step, the gap is positive at
both ends of that step: only the search between its critical points finds the impact.
A missed root would let the pendulum pass through the stop to -A and come back.
"""

from __future__ import annotations

import math

from pendimpact_ros.core.params import Params
from pendimpact_ros.core.simulator import Simulator
import pytest
from scipy import special

OMEGA = 0.75            # pendulum frequency sqrt(g / l) [rad/s]
ALPHA = 0.1             # clearance angle [rad]
LENGTH = 9.81 / OMEGA ** 2


@pytest.mark.parametrize('delta', [1e-5, 1e-8])
def test_a_graze_inside_one_step_is_an_impact(delta: float) -> None:
    amplitude = ALPHA + delta
    k = math.sin(amplitude / 2)
    m = k * k
    t_hit = special.ellipkinc(math.asin(math.sin(ALPHA / 2) / k), m) / OMEGA
    t_turn = special.ellipk(m) / OMEGA
    t_out = 2 * t_turn - t_hit
    # Steps of about 0.06 s (their local error stays near 1e-12), the turning point in
    # the middle of one of them, so that the window (t_hit, t_out) falls in that step.
    n = round(t_turn / 0.06 - 0.5)
    h = t_turn / (n + 0.5)
    assert n * h < t_hit < t_out < (n + 1) * h
    p = Params({'absorber.type': 'double', 'absorber.clearance_angle': ALPHA,
                'absorber.mass_ratio': 1e-12, 'absorber.restitution': 0.6,
                'excitation.amplitude': 0.0,
                'initial.state': [0.0, 0.0, 0.0, -2 * OMEGA * k]})
    out = Simulator(p, sample_rate=1000, fixed_step=h).advance_to(2 * t_turn)
    # Samples every millisecond fall inside the window: had the impact been missed,
    # they would show the pendulum beyond the stop, down to -A.
    inside = (out.samples.t > t_hit) & (out.samples.t < t_out)
    assert inside.sum() >= 1
    assert out.samples.s.min() >= -ALPHA - 1e-12
    assert len(out.impacts) == 1
    hit = next(iter(out.impacts))
    assert hit.stop == -1 and hit.s == -ALPHA
    assert abs(hit.t - t_hit) < 1e-4 * (t_out - t_hit)
    assert abs(hit.gap_residual) < 1e-12
    # It arrives with the speed of the closed form, l sqrt(2 omega^2 (cos alpha - cos A)),
    # a difference of energies: an error of 1e-13 in cos(phi) - cos(A), about the
    # integrator's at these steps, is a relative error of 1e-13 / (2 (cos alpha - cos A)).
    closing = 2 * math.sin(ALPHA + delta / 2) * math.sin(delta / 2)   # cos alpha - cos A
    speed = LENGTH * OMEGA * math.sqrt(2 * closing)
    assert hit.v_before == pytest.approx(-speed, rel=1e-13 / (2 * closing))
    # And it bounces: Newton's law with r = 0.6, no contact phase.
    assert hit.v_after == pytest.approx(-0.6 * hit.v_before, rel=1e-12)
    assert not hit.contact_begins

"""Continuation: the state and the phase carry over, hysteresis, a period-2 branch."""

from __future__ import annotations

import math

from helpers.files import CONFIG
import numpy as np
from pendimpact_ros.analysis import continuation as cont
from pendimpact_ros.analysis.orbit import find_orbit
from pendimpact_ros.core.errors import ConfigError
from pendimpact_ros.core.metrics import bare_amplitude
from pendimpact_ros.core.params import load
from pendimpact_ros.core.simulator import Simulator
import pytest

CLASSICAL = CONFIG / 'paper_classical.yaml'


def test_a_point_continues_the_last_one_as_one_run_with_a_phase_continuous_change() -> None:
    # Two points of 30 periods each at two frequencies are one run in which the
    # simulator's own phase-continuous set_excitation changes the frequency after 30
    # periods of the first.
    params = load(CONFIG / 'paper_single.yaml')
    points = cont.continuation(params, 'excitation.frequency', [1.4, 1.6],
                               settle_periods=30, steady_periods=5)
    sim = Simulator(params.with_overrides({'excitation.frequency': 1.4}))
    sim.run(30 * 2 * math.pi / 1.4)
    assert math.sin(sim.phase) == pytest.approx(0.0, abs=1e-9)
    sim.set_excitation(frequency=1.6)
    sim.run(30 * 2 * math.pi / 1.6)
    assert np.allclose(points[1].strobe[-1], sim.state, rtol=1e-7, atol=1e-8)
    assert [p.direction for p in points] == ['up', 'up'] and points[1].strobe.shape == (5, 4)


def test_the_classical_absorber_at_c_1_has_two_branches() -> None:
    # From rest the impactor floats in its cavity without touching the walls (the
    # structure then moves as the bare one); sweeping down from the resonance it keeps
    # hitting them, on a stable impacting orbit: two motions at the same frequency.
    params = load(CLASSICAL)
    points = cont.continuation(params, 'excitation.frequency', np.linspace(1.0, 1.4, 9),
                               direction='both')
    up = {round(p.value, 6): p for p in points if p.direction == 'up'}
    down = {round(p.value, 6): p for p in points if p.direction == 'down'}
    assert [p.direction for p in points] == ['up'] * 9 + ['down'] * 9
    for frequency in (1.0, 1.1, 1.2):
        floating, hitting = up[frequency], down[frequency]
        bare = bare_amplitude(params.with_overrides({'excitation.frequency': frequency}))
        assert floating.impacts_per_period == 0.0
        assert floating.a_ss == pytest.approx(bare, rel=1e-6)
        assert floating.period == 1 and hitting.period == 1
        assert hitting.impacts_per_period == 2.0 and hitting.a_ss > 1.05 * floating.a_ss
    # The way up leaves the floating motion with a jump; both branches agree at the top.
    assert any(p.jump for p in up.values())
    assert up[1.4].a_ss == pytest.approx(down[1.4].a_ss, rel=0.05)
    # The impacting branch is a stable periodic orbit, by shooting from its last state.
    orbit = find_orbit(params.with_overrides({'excitation.frequency': 1.1}),
                       start=down[1.1].strobe[-1])
    assert orbit.stable and orbit.period == 1 and orbit.impacts_per_period == 2.0
    assert orbit.a_ss == pytest.approx(down[1.1].a_ss, rel=1e-6)


def test_a_period_2_branch_alternates() -> None:
    params = load(CONFIG / 'paper_double.yaml')
    points = cont.continuation(params, 'excitation.frequency', [1.49, 1.5, 1.51],
                               steady_periods=8)
    for p in points:
        assert p.period == 2, p.value
        x = p.strobe[:, 0]
        assert np.all(np.abs(x[2:] - x[:-2]) < 1e-6)
        assert np.all(np.abs(x[1:] - x[:-1]) > 1e-3)
    assert find_orbit(params.with_overrides({'excitation.frequency': 1.51})).period == 2


def test_the_period_doubling_is_where_a_multiplier_passes_minus_1() -> None:
    # Two methods: the continuation sees the stroboscopic samples split into two, the
    # shooting sees the period-1 orbit's real multiplier cross -1 (a flip bifurcation).
    params = load(CONFIG / 'paper_single.yaml')
    points = cont.continuation(params, 'excitation.frequency', [1.965, 1.985])
    assert [p.period for p in points] == [1, 2]
    for point in points:
        orbit = find_orbit(params.with_overrides({'excitation.frequency': point.value}),
                           period=1, start=point.strobe[-1])
        flip = min(orbit.multipliers, key=lambda m: m.real)
        assert abs(flip.imag) < 1e-12
        assert (flip.real > -1.0) == (point.period == 1) and orbit.stable == (point.period == 1)


def test_jumps_are_steps_that_stand_out() -> None:
    def point(value: float, a_ss: float, impacts: float = 1.0) -> cont.Point:
        return cont.Point(value, 'up', a_ss, a_ss, impacts, 0.0, 1, np.zeros((1, 4)),
                          np.empty(0), np.empty(0))

    smooth_peak = [point(v, 1.0 + 3.0 * math.exp(-(v - 1.5) ** 2 / 0.002))
                   for v in np.linspace(1.3, 1.7, 21)]
    assert not any(p.jump for p in cont.mark_jumps(smooth_peak))
    step = [point(v, 1.0 + 0.01 * v + (0.5 if v > 1.5 else 0.0))
            for v in np.linspace(1.3, 1.7, 21)]
    assert [p.value for p in cont.mark_jumps(step) if p.jump] == [pytest.approx(1.52)]
    other_motion = [point(1.0, 1.0, 0.0), point(1.1, 1.2, 0.0), point(1.2, 1.45, 2.0),
                    point(1.3, 1.7, 2.0)]
    assert [p.jump for p in cont.mark_jumps(other_motion)] == [False, False, True, False]


@pytest.mark.parametrize('text, words', [
    ('excitation.frequency=1:2', 'expected NAME=FROM:TO:STEPS'),
    ('excitation.frequency=1:1:5', 'FROM != TO'),
    ('excitation.frequency=1:2:1', 'STEPS >= 2'),
    ('excitation.frequency=a:2:5', 'must be numbers'),
    ('excitation.frequency=-1:2:5', 'excitation.frequency = -1.0 is invalid'),
    ('absorber.type=1:2:3', 'absorber.type cannot vary'),
    ('model.rtol=1e-9:1e-8:3', 'model.rtol cannot vary'),
    ('absorber.restitutio=0:1:3', "did you mean 'absorber.restitution'"),
])
def test_bad_ranges_are_refused(text: str, words: str) -> None:
    with pytest.raises(ConfigError, match=words.replace('(', r'\(')):
        cont.parse_range(text)


def test_the_range_runs_upwards_whichever_way_it_is_written() -> None:
    name, values = cont.parse_range('absorber.restitution=0.8:0.2:4')
    assert name == 'absorber.restitution'
    assert list(values) == pytest.approx([0.2, 0.4, 0.6, 0.8])

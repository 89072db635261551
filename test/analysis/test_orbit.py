"""Periodic orbits by shooting: closed forms, and multipliers against finite differences."""

from __future__ import annotations

import cmath
import math

from helpers.files import CONFIG
import numpy as np
from pendimpact_ros.analysis import monodromy as mono
from pendimpact_ros.analysis import orbit as orb
from pendimpact_ros.core.errors import ConfigError
from pendimpact_ros.core.params import load, Params
from pendimpact_ros.core.simulator import Simulator
import pytest


@pytest.mark.parametrize('frequency, mass', [(1.5, 1.0), (1.2, 2.0)])
def test_bare_structure_orbit_is_the_closed_form_steady_state(
        frequency: float, mass: float) -> None:
    params = load(CONFIG / 'bare.yaml', [f'excitation.frequency={frequency}',
                                         f'structure.mass={mass}'])
    orbit = orb.find_orbit(params)
    lam = params['structure.natural_frequency']
    b = params['structure.damping']
    p0 = params['excitation.amplitude'] / mass
    # x'' + b x' + lam^2 x = p0 sin(Omega t): x = Im(X e^(i Omega t)).
    X = p0 / complex(lam ** 2 - frequency ** 2, b * frequency)
    assert orbit.period == 1
    assert orbit.state[0] == pytest.approx(X.imag, rel=1e-8)
    # To the integrator's tolerance (model.rtol = 1e-9) times 1 / (1 - |multiplier|).
    assert orbit.state[1] == pytest.approx(frequency * X.real, rel=1e-7, abs=1e-7)
    assert list(orbit.state[2:]) == [0.0, 0.0]
    T = 2.0 * math.pi / frequency
    omega_d = math.sqrt(lam ** 2 - b ** 2 / 4.0)
    expected = [cmath.exp(complex(-b / 2.0, omega_d) * T),
                cmath.exp(complex(-b / 2.0, -omega_d) * T)]
    assert len(orbit.multipliers) == 2
    for m in expected:
        assert min(abs(m - got) for got in orbit.multipliers) < 1e-12
    assert orbit.stable and orbit.min_gap is None and orbit.impacts_per_period == 0.0
    assert orbit.a_ss == pytest.approx(abs(X), rel=1e-8)


def finite_difference_monodromy(params: Params, z: np.ndarray, period: int) -> np.ndarray:
    """Return d P^N / dz by central differences of the simulator's stroboscopic map."""
    sim = Simulator(params)
    M = np.zeros((4, 4))
    for i in range(4):
        h = 1e-6 * max(1.0, abs(z[i]))
        step = np.zeros(4)
        step[i] = h
        M[:, i] = (mono.strobe(sim, z + step, period)
                   - mono.strobe(sim, z - step, period)) / (2.0 * h)
    return M


# Impacting orbits of every absorber type; the last one has a Zeno accumulation ending
# in a contact phase every other period.
CASES = [
    ('paper_single.yaml', [], 1, 0),
    ('paper_double.yaml', [], 2, 0),
    ('paper_classical.yaml', [], 1, 0),
    ('paper_single.yaml', ['excitation.frequency=2.2'], 2, 1),
]


@pytest.mark.parametrize('config, overrides, period, contacts', CASES)
def test_multipliers_from_saltation_equal_a_finite_difference_monodromy(
        config: str, overrides: list[str], period: int, contacts: int) -> None:
    params = load(CONFIG / config, overrides)
    orbit = orb.find_orbit(params)
    assert orbit.period == period and orbit.residual < 1e-8
    assert orbit.impacts_per_period >= 1 and orbit.contact_phases == contacts
    numeric = finite_difference_monodromy(params, orbit.state, period)
    scale = np.max(np.abs(numeric))
    assert np.max(np.abs(orbit.monodromy - numeric)) < 1e-4 * scale
    expected = np.linalg.eigvals(numeric)
    for m in orbit.multipliers:
        assert np.min(np.abs(expected - m)) < 1e-4
    assert orbit.stable


def test_a_contact_phase_gives_zero_multipliers() -> None:
    orbit = orb.find_orbit(load(CONFIG / 'paper_single.yaml', ['excitation.frequency=2.2']))
    moduli = np.sort(np.abs(orbit.multipliers))
    assert moduli[0] < 1e-12 and moduli[1] < 1e-12 and moduli[2] > 0.1


def test_an_unstable_orbit_is_found_and_called_unstable() -> None:
    # At Omega = 1.4 the classical absorber settles on no period-1 motion; the shooting
    # still finds the period-1 orbit, with a multiplier outside the unit circle.
    params = load(CONFIG / 'paper_classical.yaml', ['excitation.frequency=1.4'])
    orbit = orb.find_orbit(params, period=1)
    assert orbit.residual < 1e-8 and not orbit.stable
    assert np.max(np.abs(orbit.multipliers)) > 1.5
    numeric = np.linalg.eigvals(finite_difference_monodromy(params, orbit.state, 1))
    assert np.max(np.abs(numeric)) == pytest.approx(np.max(np.abs(orbit.multipliers)),
                                                    rel=1e-4)


def test_shooting_from_a_given_state_and_the_smallest_period() -> None:
    params = load(CONFIG / 'paper_single.yaml')
    settled = orb.find_orbit(params)
    # Started near the orbit and asked for period 2, it reports the orbit's own period 1.
    orbit = orb.find_orbit(params, period=2, start=settled.state + [0.01, 0.0, 0.01, 0.0])
    assert orbit.period == 1
    assert np.allclose(orbit.state, settled.state, rtol=1e-7, atol=1e-8)
    assert np.allclose(orbit.multipliers, settled.multipliers, atol=1e-7)


def test_the_period_2_orbit_alternates() -> None:
    params = load(CONFIG / 'paper_double.yaml')
    orbit = orb.find_orbit(params)
    assert orbit.period == 2
    sim = Simulator(params)
    once = mono.strobe(sim, orbit.state, 1)
    twice = mono.strobe(sim, once, 1)
    assert np.max(np.abs(once - orbit.state)) > 1e-2
    assert np.max(np.abs(twice - orbit.state)) < 1e-8


def test_min_gap_is_the_closest_approach_of_a_sampled_flight() -> None:
    # The double-stop orbit approaches a stop between impacts without touching it: the
    # Hermite estimate agrees with a far denser sampling.
    params = load(CONFIG / 'paper_double.yaml')
    orbit = orb.find_orbit(params)
    assert orbit.min_gap is not None and 0.0 < orbit.min_gap < 0.2
    dense = Simulator(params.with_overrides({'initial.state': list(orbit.state)}),
                      sample_rate=20000.0)
    s = dense.run(2 * params.excitation_period, steady_periods=2).output.samples.s
    alpha = params['absorber.clearance_angle']
    gaps = np.minimum(alpha + s, alpha - s)
    # Minima of the samples away from the impacts (where the gap of the nearest sample is
    # below 1e-4 rad).
    inner = (gaps[1:-1] < gaps[:-2]) & (gaps[1:-1] < gaps[2:]) & (gaps[1:-1] > 1e-3)
    assert orbit.min_gap == pytest.approx(np.min(gaps[1:-1][inner]), abs=1e-7)


def test_bad_inputs_are_refused() -> None:
    params = load(CONFIG / 'paper_single.yaml')
    with pytest.raises(ConfigError, match='start state .* pendulum angle'):
        orb.find_orbit(params, start=[0.0, 0.0, -1.0, 0.0])
    with pytest.raises(ConfigError, match='period 0 is invalid'):
        orb.find_orbit(params, period=0)
    with pytest.raises(ConfigError, match='4 finite numbers'):
        orb.find_orbit(params, start=[0.0, 0.0])
    with pytest.raises(ConfigError, match="needs model.integrator 'event'"):
        orb.find_orbit(params.with_overrides({'model.integrator': 'euler'}))

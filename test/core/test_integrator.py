"""
The event-driven integrator against closed forms and invariants (docs/engine.md).

No expected number here comes from an earlier run of this code: each is a closed form,
a conservation law, or a limit the physics must reach.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
import pickle
import subprocess
import sys
from typing import Any

import numpy as np
from pendimpact_ros.core import model
from pendimpact_ros.core.errors import ConfigError, IntegrationError
from pendimpact_ros.core.integrator import events
from pendimpact_ros.core.integrator import tableau
from pendimpact_ros.core.metrics import bare_amplitude
from pendimpact_ros.core.params import Params
from pendimpact_ros.core.simulator import Simulator, Status
import pytest
from scipy import integrate, optimize, special

TIGHT = {'model.rtol': 1e-12, 'model.atol': 1e-14}


def params(**values: object) -> Params:
    """Build Params from keyword arguments with '__' standing for '.'."""
    return Params({k.replace('__', '.'): v for k, v in values.items()})


# -- the bare structure ----------------------------------------------------------------


def _bare_closed_form(t: np.ndarray, lam: float, b: float, p0: float,
                      om: float) -> np.ndarray:
    """x(t) of x'' + b x' + lam^2 x = p0 sin(om t) from rest."""
    amp = p0 / math.hypot(lam * lam - om * om, b * om)
    psi = math.atan2(b * om, lam * lam - om * om)
    xp0 = -amp * math.sin(psi)
    vp0 = amp * om * math.cos(psi)
    wd = math.sqrt(lam * lam - b * b / 4)
    a = -xp0
    bb = (-vp0 + b * a / 2) / wd
    return amp * np.sin(om * t - psi) + np.exp(-b * t / 2) * (
        a * np.cos(wd * t) + bb * np.sin(wd * t))


@pytest.mark.parametrize('om', [1.5, 0.7, 2.5])
def test_bare_structure_follows_the_closed_form(om: float) -> None:
    p = params(absorber__type='none', excitation__frequency=om, **{
        k.replace('.', '__'): v for k, v in TIGHT.items()})
    out = Simulator(p, sample_rate=20).advance_to(60.0)
    x = _bare_closed_form(out.samples.t, 1.5, 0.1, 0.5, om)
    assert np.max(np.abs(out.samples.x - x)) < 1e-9 * np.max(np.abs(x))
    # Samples fall on k / rate exactly.
    assert np.array_equal(out.samples.t, np.arange(len(out.samples)) / 20)


@pytest.mark.parametrize('om', [1.5, 0.7, 2.5])
def test_bare_steady_amplitude_and_damping_loss(om: float) -> None:
    # The window must start late enough for the transient, e^(-b t / 2), to have gone.
    p = params(absorber__type='none', excitation__frequency=om)
    result = Simulator(p).run(600.0, steady_periods=10)
    amp = bare_amplitude(p)
    if om == 1.5:
        assert amp == pytest.approx(0.5 / (0.1 * 1.5))      # 3.333 m at resonance
    assert result.metrics.a_ss == pytest.approx(amp, rel=1e-6)
    assert result.metrics.suppression == pytest.approx(1.0, rel=1e-6)
    # Energy dissipated per cycle of harmonic motion: pi d Omega X^2.
    assert result.metrics.damping_loss_per_period == pytest.approx(
        math.pi * 0.1 * om * amp * amp, rel=1e-5)
    assert result.impacts == 0


# -- impacts with known times: the classical absorber on a vanishing spring --------------
#
# With lambda -> 0, b = 0 and a constant force F on the structure, the impactor's motion
# relative to the main mass is exactly a ball under the constant acceleration -F/m1
# between two walls: every impact time, bounce and accumulation point is a closed form.

C_GAP = 1.0
V0 = 0.3
ACC = 0.2


def _ball(r: float, **more: object) -> Simulator:
    p = params(absorber__type='classical', structure__natural_frequency=1e-7,
               structure__damping=0.0, excitation__amplitude=0.0, absorber__gap=C_GAP,
               absorber__restitution=r, initial__state=[0.0, 0.0, 0.0, V0],
               model__rtol=1e-12, model__atol=1e-14, **more)
    sim = Simulator(p, sample_rate=10)
    sim.set_external_force(-ACC)   # the structure accelerates left: the ball is pressed right
    return sim


def test_free_flight_onto_a_stop_has_the_closed_form_time() -> None:
    out = _ball(0.6).advance_to(5.0)
    t1 = (-V0 + math.sqrt(V0 * V0 + 2 * ACC * C_GAP)) / ACC
    first = next(iter(out.impacts))
    assert abs(first.t - t1) < 1e-10
    assert first.stop == 1
    assert first.v_before == pytest.approx(-(V0 + ACC * t1), rel=1e-10)
    assert abs(first.gap_residual) < 1e-12


@pytest.mark.parametrize('r', [0.3, 0.6, 0.9])
def test_bounces_and_their_accumulation_end_in_contact(r: float) -> None:
    sim = _ball(r)
    tail = 2 * r / (1 - r) * 1.2 / ACC + 5.0
    out = sim.advance_to(2.0 + tail)
    t1 = (-V0 + math.sqrt(V0 * V0 + 2 * ACC * C_GAP)) / ACC
    v1 = V0 + ACC * t1
    times = out.impacts.t
    k = np.arange(len(times))
    # t_k = t1 + sum_{i<k} 2 r^(i+1) v1 / a; the normal speed falls by r at each impact.
    expected = t1 + 2 * v1 / ACC * r * (1 - r ** k) / (1 - r)
    np.testing.assert_allclose(times, expected, rtol=0, atol=1e-8)
    np.testing.assert_allclose(out.impacts.v_before, -v1 * r ** k, rtol=1e-8)
    # The sequence is cut by contact when the next bounce would be shorter than the
    # shortest resolved flight, t_min, which leaves at most t_min / (1 - r) of it.
    t_inf = t1 + 2 * r * v1 / (ACC * (1 - r))
    assert out.impacts.contact_begins[-1] and not out.impacts.contact_begins[:-1].any()
    t_min = events.MIN_FLIGHT_FRACTION * 2 * math.pi / 1.5
    assert 0 <= t_inf - times[-1] <= t_min / (1 - r)
    assert 2 * r * abs(out.impacts.v_before[-1]) / ACC <= t_min
    assert out.impacts.v_after[-1] == 0.0
    # Then the ball rests on the right wall while the force presses it there.
    after = out.samples.t > times[-1]
    assert np.all(out.samples.mode[after] == 1)
    assert np.all(out.samples.s[after] == C_GAP) and np.all(out.samples.sd[after] == 0.0)
    assert sim.in_contact == 1


def test_restitution_zero_ends_in_persistent_contact_at_once() -> None:
    sim = _ball(0.0)
    result = sim.run(10.0)
    assert len(result.output.impacts) == 1
    only = next(iter(result.output.impacts))
    assert only.contact_begins and only.v_after == 0.0 and only.stop_index == 1
    assert sim.in_contact == 1 and result.contact_phases == 1
    # A run that starts resting on the stop counts that contact phase too.
    assert sim.run(1.0).contact_phases == 1


def test_restitution_one_keeps_energy_and_bounces_forever() -> None:
    sim = _ball(1.0)
    out = sim.advance_to(30.0)
    t1 = (-V0 + math.sqrt(V0 * V0 + 2 * ACC * C_GAP)) / ACC
    v1 = V0 + ACC * t1
    np.testing.assert_allclose(np.diff(out.impacts.t), 2 * v1 / ACC, rtol=1e-9)
    np.testing.assert_allclose(out.impacts.energy_lost, 0.0, atol=1e-13)
    assert not out.impacts.contact_begins.any()
    assert abs(sim.energy().residual) < 1e-9


def test_liftoff_when_the_contact_force_turns_tensile() -> None:
    # At rest on the left wall, pressed by P0 sin(Omega t) for t < pi/Omega: the contact
    # force changes sign at pi / Omega; then the ball leaves with g ~ t^3 and, in the
    # structure's frame, y'' = -P0 sin(Omega t) until it reaches the right wall.
    om, p0 = 1.5, 0.5
    p = params(absorber__type='classical', structure__natural_frequency=1e-7,
               structure__damping=0.0, excitation__amplitude=p0, excitation__frequency=om,
               absorber__gap=C_GAP, initial__state=[0.0, 0.0, -C_GAP, 0.0], **{
                   k.replace('.', '__'): v for k, v in TIGHT.items()})
    sim = Simulator(p, sample_rate=200)
    out = sim.advance_to(0.999 * math.pi / om)
    assert sim.in_contact == 0 and np.all(out.samples.mode == 0)
    out = sim.advance_to(1.001 * math.pi / om)
    assert sim.in_contact is None
    left = out.samples.t[out.samples.mode == -1][0]
    assert left - 1 / 200 < math.pi / om <= left
    t_l = math.pi / om
    out = sim.advance_to(20.0)

    def y(t: float) -> float:
        return -C_GAP + p0 / om ** 2 * math.sin(om * t) + p0 / om * (t - t_l)

    t_hit = optimize.brentq(lambda t: y(t) - C_GAP, t_l + 1e-3, 20.0, xtol=1e-14)
    first = next(iter(out.impacts))
    assert first.stop == 1 and abs(first.t - t_hit) < 1e-8
    flight = (out.samples.t > t_l) & (out.samples.t < t_hit)
    np.testing.assert_allclose(out.samples.s[flight],
                               [y(t) for t in out.samples.t[flight]], atol=1e-9)


# -- the pendulum ---------------------------------------------------------------------


@pytest.mark.parametrize('phi0', [0.05, 0.5, 1.2])
def test_pendulum_falls_onto_the_stop_in_a_quarter_period(phi0: float) -> None:
    # A nearly massless pendulum released at phi0 on a fixed structure reaches phi = 0
    # after K(sin^2(phi0 / 2)) / omega: a quarter of the nonlinear pendulum's period.
    p = params(absorber__type='single', absorber__mass_ratio=1e-12,
               excitation__amplitude=0.0, initial__state=[0.0, 0.0, phi0, 0.0],
               model__rtol=1e-12, model__atol=1e-15)
    out = Simulator(p).advance_to(10.0)
    quarter = special.ellipk(math.sin(phi0 / 2) ** 2) / 0.75
    first = next(iter(out.impacts))
    assert abs(first.t - quarter) < 1e-9
    assert abs(first.gap_residual) < 1e-12
    # Energy: the bob arrives with l phi' = sqrt(2 g l (1 - cos phi0)).
    ln = 9.81 / 0.75 ** 2
    assert -first.v_before == pytest.approx(math.sqrt(2 * 9.81 * ln * (1 - math.cos(phi0))),
                                            rel=1e-9)


def test_small_oscillations_follow_the_linear_two_dof_response() -> None:
    # Without stops in reach and at small amplitude the pendulum is a tuned mass: the
    # response is Im(Q e^{i Omega t}) with (K - Omega^2 M + i Omega C) Q = F.
    mu, om_p, om, lam, b, p0 = 0.04, 0.75, 1.2, 1.5, 0.1, 1e-4
    ln = 9.81 / om_p ** 2
    M = np.array([[1 + mu, mu * ln], [mu * ln, mu * ln * ln]])
    Kmat = np.diag([lam * lam, mu * 9.81 * ln])
    C = np.diag([b, 0.0])
    Q = np.linalg.solve(Kmat - om * om * M + 1j * om * C, np.array([p0, 0.0]))
    state = [Q[0].imag, om * Q[0].real, Q[1].imag, om * Q[1].real]
    p = params(absorber__type='double', absorber__clearance_angle=1.5, absorber__mass_ratio=mu,
               excitation__amplitude=p0, excitation__frequency=om, initial__state=state,
               model__rtol=1e-12, model__atol=1e-16)
    out = Simulator(p, sample_rate=10).advance_to(100.0)
    t = out.samples.t
    x = (Q[0] * np.exp(1j * om * t)).imag
    phi = (Q[1] * np.exp(1j * om * t)).imag
    assert len(out.impacts) == 0
    assert np.max(np.abs(out.samples.x - x)) < 1e-6 * np.max(np.abs(x))
    assert np.max(np.abs(out.samples.s - phi)) < 1e-6 * np.max(np.abs(phi))


@pytest.mark.parametrize('kind, size', [('double', 'absorber__clearance_angle'),
                                        ('classical', 'absorber__gap')])
def test_vanishing_clearance_locks_the_absorber_to_the_structure(kind: str, size: str) -> None:
    # As the clearance goes to zero the absorber moves with the main mass: a structure of
    # mass (1 + mu) m1, amplitude p0 / sqrt((lam^2 - (1 + mu) Omega^2)^2 + (b Omega)^2).
    result = Simulator(params(absorber__type=kind, **{size: 1e-8})).run(300.0)
    mu, lam, b, p0, om = 0.04, 1.5, 0.1, 0.5, 1.5
    locked = p0 / math.hypot(lam * lam - (1 + mu) * om * om, b * om)
    assert result.metrics.a_ss == pytest.approx(locked, rel=1e-4)


def test_classical_absorber_strikes_four_times_a_period() -> None:
    # The paper, section 3: c = 1, mu = 0.04, r = 0.6 at Omega = 1.5: four impacts a period.
    p = params(absorber__type='classical', absorber__gap=1.0, absorber__mass_ratio=0.04,
               absorber__restitution=0.6, excitation__frequency=1.5)
    result = Simulator(p).run(300.0, steady_periods=20)
    assert result.metrics.impacts_per_period == 4.0


# -- invariants over long runs --------------------------------------------------------

LONG_CASES: dict[str, dict[str, Any]] = {
    'single': {},
    'double': {'absorber.type': 'double'},
    'classical': {'absorber.type': 'classical'},
    'none': {'absorber.type': 'none'},
    'single r=0': {'absorber.restitution': 0.0},
    'single paper': {'model.formulation': 'paper'},
    'double tiny gap': {'absorber.type': 'double', 'absorber.clearance_angle': 1e-4},
}


@pytest.mark.parametrize('case', LONG_CASES)
def test_energy_balance_closes_over_300_s(case: str) -> None:
    # input work = change of T + V + damping loss + impact loss, to 100 rtol of the work
    # (1e-7 at the default tolerance), and the residual falls with the tolerance (the
    # energy integrals ride along outside the error control, so not in proportion).
    residuals = []
    for rtol in (1e-9, 1e-11):
        sim = Simulator(Params(LONG_CASES[case]).with_overrides({'model.rtol': rtol}))
        sim.run(300.0)
        budget = sim.energy()
        assert budget.work_in > 50.0      # the excitation did real work
        assert abs(budget.residual) < 100 * rtol * budget.work_in, budget
        residuals.append(abs(budget.residual))
    assert residuals[1] < residuals[0] / 3


@pytest.mark.parametrize('case', ['single', 'double', 'classical', 'single r=0',
                                  'double tiny gap'])
def test_every_impact_keeps_momentum_and_reverses_by_r(case: str) -> None:
    p = Params(LONG_CASES[case])
    sim = Simulator(p)
    out = sim.advance_to(150.0)
    P = model.pack(p)
    r = p['absorber.restitution']
    assert len(out.impacts) > 20
    for e in out.impacts:
        before = model.momentum(P, e.xd_before, e.s, e.sd_before)
        after = model.momentum(P, e.xd_after, e.s, e.sd_after)
        assert after == pytest.approx(before, rel=1e-12, abs=1e-14)
        expected = 0.0 if e.contact_begins else pytest.approx(-r * e.v_before, rel=1e-12)
        assert e.v_after == expected
        assert abs(e.gap_residual) < 1e-12
        # The stop is where the event says, and carries the label it gives.
        assert e.s == P[model.P_STOP_POS + 2 * e.stop_index]
        assert e.stop == P[model.P_STOP_LABEL + e.stop_index]


# -- order of convergence, the Euler scheme, bounded work ------------------------------


def _x_at(p: Params, t_end: float, **kw: object) -> np.ndarray:
    out = Simulator(p, sample_rate=1.0, **kw).advance_to(t_end)  # type: ignore[arg-type]
    return np.concatenate([out.samples.x, out.samples.s])


def test_measured_order_is_eight() -> None:
    # Smooth motion (no stop within reach): the global error of fixed steps h falls as h^8.
    p = params(absorber__type='double', absorber__clearance_angle=1.5,
               initial__state=[0.5, 0.0, 0.3, 0.0])
    ref = _x_at(p.with_overrides({'model.rtol': 1e-13, 'model.atol': 1e-15}), 20.0)
    steps = [1.0, 0.5, 0.25]
    errors = [np.max(np.abs(_x_at(p, 20.0, fixed_step=h) - ref)) for h in steps]
    orders = np.log2(np.array(errors[:-1]) / errors[1:])
    assert np.all((orders > 7.4) & (orders < 8.6)), (errors, orders)


def test_euler_scheme_converges_to_the_event_driven_answer() -> None:
    p = params(absorber__type='single')
    ref = Simulator(p.with_overrides(TIGHT), sample_rate=10).advance_to(12.0).samples.x
    errors = []
    for dt in (4e-3, 2e-3, 1e-3, 5e-4):
        euler = p.with_overrides({'model.integrator': 'euler', 'model.euler_step': dt})
        x = Simulator(euler, sample_rate=10).advance_to(12.0).samples.x
        errors.append(float(np.max(np.abs(x - ref))))
    ratios = np.array(errors[:-1]) / errors[1:]
    # First order: halving the step halves the error.
    assert np.all((ratios > 1.6) & (ratios < 2.6)), (errors, ratios)
    assert errors[-1] < 0.01


@pytest.mark.parametrize('values', [
    {'absorber.restitution': 1e-9},
    {'absorber.restitution': 1.0 - 1e-9},
    {'absorber.type': 'double', 'absorber.clearance_angle': 1e-9},
    {'absorber.type': 'double', 'absorber.clearance_angle': 1e-9, 'absorber.restitution': 1.0},
    {'absorber.type': 'double', 'absorber.clearance_angle': 1e-12, 'absorber.restitution': 1.0},
    {'absorber.type': 'classical', 'absorber.gap': 1e-9, 'absorber.restitution': 0.9999},
    {'absorber.type': 'classical', 'absorber.gap': 1e-12},
], ids=str)
def test_work_per_simulated_second_is_bounded(values: dict[str, object]) -> None:
    # No flight shorter than t_min is resolved, so there are at most duration / t_min
    # impacts, whatever r and the clearance are; and each costs a bounded number of
    # right-hand-side evaluations. (Unbounded, an elastic rattle in a clearance of
    # 1e-12 rad gives ~3e5 impacts per simulated second, growing as the gap shrinks.)
    duration = 100.0
    p = Params(values)
    t_min = events.MIN_FLIGHT_FRACTION * events.time_scale(model.pack(p))
    baseline = Simulator(Params()).run(duration).rhs_evaluations
    result = Simulator(p).run(duration)
    assert result.impacts <= duration / t_min
    assert result.rhs_evaluations <= 2 * baseline + 20 * result.impacts


# -- the stepping API -----------------------------------------------------------------


def test_pieces_equal_one_call_and_samples_are_on_the_grid() -> None:
    p = Params({'absorber.type': 'double'})
    whole = Simulator(p, sample_rate=100).advance_to(30.0)
    sim = Simulator(p, sample_rate=100)
    pieces = [sim.advance_to(t) for t in np.arange(0.013, 30.0, 0.0137).tolist() + [30.0]]
    t = np.concatenate([o.samples.t for o in pieces])
    x = np.concatenate([o.samples.x for o in pieces])
    assert np.array_equal(t, whole.samples.t)
    assert np.array_equal(t, np.arange(3001) / 100)
    # Different internal steps, same motion to the tolerance.
    assert np.max(np.abs(x - whole.samples.x)) < 1e-6
    assert sum(len(o.impacts) for o in pieces) == len(whole.impacts)


def test_frequency_change_keeps_the_force_continuous() -> None:
    sim = Simulator(Params(), sample_rate=1000)
    first = sim.advance_to(10.0)
    sim.set_excitation(frequency=0.9)
    second = sim.advance_to(20.0)
    force = np.concatenate([first.samples.force, second.samples.force])
    # |dF/dt| <= P0 Omega: no sample-to-sample jump beyond that bound.
    assert np.max(np.abs(np.diff(force))) <= 0.5 * 1.5 / 1000 * 1.001
    assert sim.excitation == (0.5, 0.9)
    # And it changes the response: compare with an unchanged run.
    same = Simulator(Params(), sample_rate=1000).advance_to(20.0).samples.x
    assert np.max(np.abs(np.concatenate([first.samples.x, second.samples.x]) - same)) > 0.1


def test_bad_commands_are_refused_and_change_nothing() -> None:
    sim = Simulator(Params())
    for bad in ({'amplitude': -1.0}, {'frequency': 0.0}, {'frequency': math.nan},
                {'amplitude': math.inf}):
        with pytest.raises(ConfigError):
            sim.set_excitation(**bad)
    with pytest.raises(ConfigError):
        sim.set_external_force(math.nan)
    with pytest.raises(ConfigError):
        sim.advance_to(-1.0)
    assert sim.excitation == (0.5, 1.5) and sim.external_force == 0.0


def test_failure_stops_the_simulator_until_reset() -> None:
    sim = Simulator(Params(), sample_rate=10)
    sim.advance_to(1.0)
    sim._y[0] = math.nan        # what no valid input can do: a non-finite state
    with pytest.raises(IntegrationError, match='non-finite'):
        sim.advance_to(2.0)
    assert sim.status is Status.FAILED
    with pytest.raises(IntegrationError, match='reset'):
        sim.advance_to(3.0)
    sim.reset()
    # mypy keeps sim.status narrowed to FAILED across the reset() that changes it.
    assert sim.status is Status.OK and sim.episode == 1  # type: ignore[comparison-overlap]
    out = sim.advance_to(3.0)
    assert out.samples.t[0] > 1.0 and np.all(np.isfinite(out.samples.x))


# Explicit Euler with lambda dt = 10 is unstable: x grows tenfold a step until it overflows.
DIVERGING = {'model.integrator': 'euler', 'model.euler_step': 0.1,
             'structure.natural_frequency': 100.0}


def test_a_failure_carries_the_output_up_to_it_and_its_time() -> None:
    sim = Simulator(Params(DIVERGING), sample_rate=10)
    sim.advance_to(0.5)
    with pytest.raises(IntegrationError, match='non-finite') as caught:
        sim.advance_to(1000.0)
    error = caught.value
    assert error.t == sim.t and 0.5 < error.t < 1000.0
    assert f'{error.t:.9g}' in str(error)
    # What the failing call produced: the samples after 0.5 s on the grid, all finite,
    # up to the last grid point before the step that overflowed.
    samples = error.output.samples
    assert len(samples) > 10
    np.testing.assert_array_equal(samples.t, np.arange(6, 6 + len(samples)) / 10)
    assert np.all(np.isfinite(samples.x)) and np.max(np.abs(samples.x)) > 1e100
    assert 0.0 <= error.t - samples.t[-1] <= 0.2 + 1e-9
    # It pickles with its attributes, as an error sent from a worker process must.
    again = pickle.loads(pickle.dumps(error))
    assert isinstance(again, IntegrationError) and str(again) == str(error)
    assert again.t == error.t
    np.testing.assert_array_equal(again.output.samples.data, samples.data)
    # A simulator that failed before produces nothing, at the time it stopped.
    with pytest.raises(IntegrationError, match='reset') as later:
        sim.advance_to(1001.0)
    assert later.value.t == error.t and len(later.value.output.samples) == 0
    assert len(later.value.output.impacts) == 0


def test_reset_restores_the_initial_state_and_keeps_time() -> None:
    p = Params()
    sim = Simulator(p, sample_rate=10)
    sim.advance_to(50.0)
    sim.reset()
    assert sim.t == 50.0 and sim.state == (0.0, 0.0, 0.0, 0.0) and sim.phase == 0.0
    later = sim.advance_to(60.0).samples
    fresh = Simulator(p, sample_rate=10).advance_to(10.0).samples
    np.testing.assert_allclose(later.x, fresh.x[1:], atol=1e-12)


def test_interpreted_path_gives_the_compiled_results(tmp_path: Path) -> None:
    # The same kernels run as plain Python where numba is missing or disabled.
    script = (
        'import json; from pendimpact_ros.core.params import Params;'
        'from pendimpact_ros.core.simulator import Simulator;'
        "o = Simulator(Params({'absorber.type': 'double'}), sample_rate=5).advance_to(25.0);"
        'print(json.dumps([o.samples.x.tolist(), o.impacts.t.tolist()]))')
    env = dict(os.environ, NUMBA_DISABLE_JIT='1')
    done = subprocess.run([sys.executable, '-c', script], env=env, capture_output=True,
                          text=True, check=True, timeout=600)
    x, t = json.loads(done.stdout)
    out = Simulator(Params({'absorber.type': 'double'}), sample_rate=5).advance_to(25.0)
    np.testing.assert_allclose(x, out.samples.x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(t, out.impacts.t, rtol=0, atol=1e-12)
    assert len(t) > 3


def test_over_the_top_the_pendulum_strikes_the_back_face_of_the_single_stop() -> None:
    # Leaving the stop at phi' = 2 rad/s > 2 omega, a nearly massless pendulum goes over the
    # top and comes down onto the other face of the bar, at phi = 2 pi, after
    # int_0^2pi dphi / sqrt(phi0'^2 - 2 omega^2 (1 - cos phi)), as fast as it left.
    w, rate = 0.75, 2.0
    p = params(absorber__type='single', absorber__mass_ratio=1e-12, excitation__amplitude=0.0,
               initial__state=[0.0, 0.0, 0.0, rate], model__rtol=1e-12, model__atol=1e-15)
    out = Simulator(p).advance_to(20.0)
    first = next(iter(out.impacts))
    t_hit = integrate.quad(lambda f: 1 / math.sqrt(rate ** 2 - 2 * w ** 2 * (1 - math.cos(f))),
                           0.0, 2 * math.pi, epsabs=1e-14, epsrel=1e-13)[0]
    assert first.stop == 0 and first.stop_index == 1 and first.s == 2 * math.pi
    assert abs(first.t - t_hit) < 1e-9
    assert first.v_before == pytest.approx(-rate * 9.81 / w ** 2, rel=1e-9)


def test_tableau_satisfies_the_order_conditions() -> None:
    # The quadrature conditions sum b c^k = 1 / (k + 1) up to k = 7, consistent rows, and
    # an extension that starts at y0 with slope f0 and ends at y1 with slope f1.
    assert np.allclose([tableau.B @ tableau.C[:12] ** k for k in range(8)],
                       [1 / (k + 1) for k in range(8)], rtol=0, atol=1e-14)
    assert np.allclose(tableau.A.sum(axis=1), tableau.C, atol=1e-14)
    assert tableau.E5.sum() == pytest.approx(0.0, abs=1e-14)
    ones = tableau.DENSE_BASIS.sum(axis=1)                 # phi_j(1)
    slopes = tableau.DENSE_BASIS @ np.arange(1, 8)         # phi_j'(1)
    assert np.allclose(ones, [1, 0, 0, 0, 0, 0, 0]) and tableau.DENSE_BASIS[0, 0] == 1
    assert np.allclose(slopes, [1, -1, -1, 0, 0, 0, 0])

"""
Compliant contact at the stops (docs/contact.md) against closed forms and invariants.

The contact of a free impactor against a cavity wall is a two-body problem with the
reduced mass m1 m2 / (m1 + m2): undamped, its duration, peak force and penetration are
closed forms (Hertz's for k d^n, the harmonic oscillator's for k d); damped, the
restitution it returns is that of a one-parameter equation, solved here independently
with scipy. None of the expected numbers comes from an earlier run of this code.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from typing import Any

import numpy as np
from pendimpact_ros.core import model
from pendimpact_ros.core import records
from pendimpact_ros.core.errors import ConfigError
from pendimpact_ros.core.params import Params
from pendimpact_ros.core.simulator import Simulator
import pytest
from scipy import integrate, optimize, special

MU = 0.04
M_EFF = MU / (1.0 + MU)          # reduced mass per unit m1, m1 = 1 kg [kg]
GAP = 0.01
TIGHT = {'model.rtol': 1e-12, 'model.atol': 1e-15}
SINGLE = {'absorber.type': 'single'}


def impactor(contact: str, speed: float, **more: Any) -> Params:
    """Return a free impactor flying at a cavity wall: no spring, damping or excitation."""
    values: dict[str, Any] = {
        'absorber.type': 'classical', 'structure.natural_frequency': 1e-7,
        'structure.damping': 0.0, 'excitation.amplitude': 0.0, 'absorber.gap': GAP,
        'absorber.mass_ratio': MU, 'initial.state': [0.0, 0.0, 0.0, speed],
        'model.contact': contact, 'contact.stiffness': 1e7, **TIGHT}
    values.update({k.replace('__', '.'): v for k, v in more.items()})
    return Params(values)


def first_contact(params: Params, speed: float) -> records.ImpactEvent:
    """Simulate until the first contact has ended and return its record."""
    out = Simulator(params).advance_to(GAP / speed + 0.05)
    return next(iter(out.impacts))


# -- undamped: closed forms --------------------------------------------------------------


def hertz(k: float, n: float, v: float) -> tuple[float, float, float]:
    """Duration, peak force and penetration of m d'' = -k d^n from d = 0, d' = v."""
    q = n + 1.0
    d_max = (q * M_EFF * v * v / (2.0 * k)) ** (1.0 / q)
    # t = 2 (d_max / v) int_0^1 du / sqrt(1 - u^q) = 2 (d_max / v) B(1/q, 1/2) / q
    duration = 2.0 * d_max / v * special.beta(1.0 / q, 0.5) / q
    return duration, k * d_max ** n, d_max


@pytest.mark.parametrize('speed', [0.1, 1.0, 10.0])
def test_undamped_hertz_contact_has_the_closed_form_duration_and_peak_force(
        speed: float) -> None:
    event = first_contact(impactor('hunt_crossley', speed, absorber__restitution=1.0), speed)
    duration, force, depth = hertz(1e7, 1.5, speed)
    assert event.duration == pytest.approx(duration, rel=1e-9)
    assert event.force_max == pytest.approx(force, rel=1e-9)
    assert event.penetration_max == pytest.approx(depth, rel=1e-9)
    # The onset is the rigid impact's time and place; the impactor leaves as fast as it came.
    assert event.t == pytest.approx(GAP / speed, rel=1e-12) and event.s == GAP
    assert event.v_before == pytest.approx(-speed, rel=1e-12)
    assert event.v_after == pytest.approx(speed, rel=1e-9)
    assert event.impulse == pytest.approx(2.0 * M_EFF * speed, rel=1e-9)
    assert event.energy_lost == 0.0 and not event.contact_begins


def test_hertz_contact_scales_as_v_to_the_minus_one_fifth_and_six_fifths() -> None:
    speeds = np.array([0.1, 1.0, 10.0])
    events = [first_contact(impactor('hunt_crossley', v, absorber__restitution=1.0), v)
              for v in speeds]
    slope_t = np.polyfit(np.log(speeds), np.log([e.duration for e in events]), 1)[0]
    slope_f = np.polyfit(np.log(speeds), np.log([e.force_max for e in events]), 1)[0]
    assert slope_t == pytest.approx(-0.2, abs=1e-9)
    assert slope_f == pytest.approx(1.2, abs=1e-9)


@pytest.mark.parametrize('n', [1.0, 2.5])
def test_other_exponents_follow_their_closed_forms(n: float) -> None:
    event = first_contact(impactor('hunt_crossley', 1.0, absorber__restitution=1.0,
                                   contact__exponent=n), 1.0)
    duration, force, _ = hertz(1e7, n, 1.0)
    assert event.duration == pytest.approx(duration, rel=1e-9)
    assert event.force_max == pytest.approx(force, rel=1e-9)


@pytest.mark.parametrize('speed', [0.1, 3.0])
def test_undamped_kelvin_voigt_contact_lasts_half_its_period(speed: float) -> None:
    k = 1e5
    event = first_contact(impactor('kelvin_voigt', speed, absorber__restitution=1.0,
                                   contact__stiffness=k), speed)
    omega = math.sqrt(k / M_EFF)
    assert event.duration == pytest.approx(math.pi / omega, rel=1e-10)
    assert event.penetration_max == pytest.approx(speed / omega, rel=1e-10)
    assert event.force_max == pytest.approx(k * speed / omega, rel=1e-10)


# -- damped: the restitution an isolated contact returns -----------------------------------


def hunt_crossley_restitution(damping: float, n: float) -> float:
    """Restitution of x'' = -x^n (1 + D x') from x = 0, x' = 1 (every HC contact, scaled)."""
    def stop_out(t: float, y: np.ndarray) -> float:
        return float(y[0])

    def stop_tensile(t: float, y: np.ndarray) -> float:
        return float(1.0 + damping * y[1])

    for event in (stop_out, stop_tensile):
        event.terminal = True      # type: ignore[attr-defined]
        event.direction = -1       # type: ignore[attr-defined]
    solution = integrate.solve_ivp(
        lambda t, y: [y[1], -max(y[0], 0.0) ** n * (1.0 + damping * y[1])], (0.0, 100.0),
        [0.0, 1.0], method='DOP853', events=(stop_out, stop_tensile), rtol=1e-12,
        atol=1e-14, first_step=1e-6)
    ends = [(times[0], which) for which, times in enumerate(solution.t_events) if len(times)]
    _, which = min(ends)
    return float(-solution.y_events[which][0][1])


RELATIONS = {
    'flores': lambda r: 8.0 * (1.0 - r) / (5.0 * r),
    'lankarani_nikravesh': lambda r: 0.75 * (1.0 - r * r),
    'gonthier': lambda r: (1.0 - r * r) / r,
}
# The accuracy docs/contact.md states for n = 1.5: r_eff - r within [low, high] over r >= r0.
STATED = {
    'flores': (0.05, -0.046, 0.0),
    'gonthier': (0.05, -0.033, 0.006),
    'lankarani_nikravesh': (0.9, 0.0, 0.014),
}


@pytest.mark.parametrize('relation', RELATIONS)
@pytest.mark.parametrize('r', [0.1, 0.3, 0.6, 0.9, 0.97])
def test_hunt_crossley_restitution_is_that_of_its_damping_relation(relation: str,
                                                                   r: float) -> None:
    speed = 2.0
    event = first_contact(impactor('hunt_crossley', speed, absorber__restitution=r,
                                   contact__damping_model=relation), speed)
    effective = event.v_after / -event.v_before
    assert effective == pytest.approx(hunt_crossley_restitution(RELATIONS[relation](r), 1.5),
                                      rel=1e-8, abs=1e-8)
    r0, low, high = STATED[relation]
    if r >= r0:
        assert low <= effective - r <= high
    # What the contact dissipates is the kinetic energy of the relative motion it took (its
    # integral rides along outside the error control, as the damping loss does).
    assert event.energy_lost == pytest.approx(0.5 * M_EFF * speed ** 2 * (1.0 - effective ** 2),
                                              rel=1e-6)


def kelvin_voigt_end(zeta: float) -> tuple[float, float]:
    """Time omega0 t_s where k d + c d' first vanishes after d = 0, d' = 1, and d'(t_s)."""
    def state(t: float) -> tuple[float, float]:
        if zeta < 1.0:
            w = math.sqrt(1.0 - zeta * zeta)
            e = math.exp(-zeta * t)
            return e * math.sin(w * t) / w, e * (math.cos(w * t) - zeta / w * math.sin(w * t))
        w = math.sqrt(zeta * zeta - 1.0)
        e = math.exp(-zeta * t)
        return e * math.sinh(w * t) / w, e * (math.cosh(w * t) - zeta / w * math.sinh(w * t))

    def force(t: float) -> float:
        d, dd = state(t)
        return d + 2.0 * zeta * dd

    # F = 2 zeta > 0 at the start; bracket its first sign change on a grid.
    end = 0.01
    while force(end) > 0.0:
        end += 0.01
    t_s = optimize.brentq(force, end - 0.01, end, xtol=1e-15, rtol=1e-15)
    return t_s, state(t_s)[1]


@pytest.mark.parametrize('r', [0.05, 0.3, 0.6, 0.9])
def test_kelvin_voigt_returns_the_requested_restitution_where_its_force_vanishes(
        r: float) -> None:
    k, speed = 1e5, 1.0
    event = first_contact(impactor('kelvin_voigt', speed, absorber__restitution=r,
                                   contact__stiffness=k), speed)
    assert event.v_after / -event.v_before == pytest.approx(r, rel=1e-9)
    # The end is where k d + c dd = 0, before d returns to 0: the closed-form solution of
    # the damped oscillator with the damping ratio that gives r there.
    zeta = optimize.brentq(lambda z: -kelvin_voigt_end(z)[1] - r, 1e-9, 50.0, xtol=1e-15)
    t_s, _ = kelvin_voigt_end(zeta)
    assert event.duration == pytest.approx(t_s / math.sqrt(k / M_EFF), rel=1e-9)
    assert event.duration < math.pi * math.sqrt(M_EFF / k)


def test_kelvin_voigt_force_is_never_tensile_and_the_impactor_leaves_the_wall() -> None:
    speed = 1.0
    sim = Simulator(impactor('kelvin_voigt', speed, absorber__restitution=0.3,
                             contact__stiffness=1e4), sample_rate=20000)
    out = sim.advance_to(GAP / speed + 0.05)
    inside = out.samples.mode == 1
    assert inside.sum() > 10
    assert np.all(out.samples.contact[inside] >= 0.0)
    # After the force lets go the impactor is still inside the wall's surface, flies out,
    # and is in free flight afterwards.
    event = next(iter(out.impacts))
    after = out.samples.t > event.t + event.duration
    assert np.any(out.samples.s[after] > GAP)
    assert np.all(out.samples.mode[after] == -1) and sim.in_contact is None


# -- long runs --------------------------------------------------------------------------

LONG_CASES: dict[str, dict[str, Any]] = {
    'single hunt_crossley': {**SINGLE, 'model.contact': 'hunt_crossley',
                             'contact.stiffness': 1e8},
    'single kelvin_voigt': {**SINGLE, 'model.contact': 'kelvin_voigt',
                            'contact.stiffness': 1e6},
    'double gonthier': {'absorber.type': 'double', 'model.contact': 'hunt_crossley',
                        'contact.damping_model': 'gonthier'},
    'classical kelvin_voigt': {'absorber.type': 'classical', 'model.contact': 'kelvin_voigt',
                               'contact.stiffness': 1e5},
    'double tiny gap, settling': {'absorber.type': 'double', 'absorber.clearance_angle': 1e-4,
                                  'model.contact': 'hunt_crossley', 'contact.stiffness': 1e8},
}


@pytest.mark.parametrize('case', LONG_CASES)
def test_energy_balance_closes_over_300_s_with_contacts(case: str) -> None:
    # input work = change of T + V (the contact's elastic energy with it) + damping loss
    # + contact losses, as for rigid stops: to 100 rtol of the work, falling with rtol.
    residuals = []
    for rtol in (1e-9, 1e-11):
        sim = Simulator(Params(LONG_CASES[case]).with_overrides({'model.rtol': rtol}))
        result = sim.run(300.0)
        assert result.impacts > 50
        budget = sim.energy()
        assert budget.work_in > 50.0 and budget.loss_impact > 0.0
        assert abs(budget.residual) < 100 * rtol * budget.work_in, budget
        residuals.append(abs(budget.residual))
    assert residuals[1] < residuals[0] / 3


def test_a_tiny_clearance_settles_into_persistent_contact() -> None:
    result = Simulator(Params(LONG_CASES['double tiny gap, settling'])).run(300.0)
    settled = result.output.impacts.contact_begins
    assert settled.any() and result.contact_phases >= settled.sum()


@pytest.mark.parametrize('contact', ['kelvin_voigt', 'hunt_crossley'])
def test_the_paper_case_converges_to_the_rigid_model_as_stiffness_grows(contact: str) -> None:
    # kelvin_voigt returns r exactly, so its limit is the rigid model at r; hunt_crossley
    # with flores returns r_eff(D(r)), so its limit is the rigid model at that r_eff.
    base = Params(SINGLE)
    r_eff = 0.6 if contact == 'kelvin_voigt' else hunt_crossley_restitution(
        RELATIONS['flores'](0.6), 1.5)
    rigid = Simulator(base.with_overrides({'absorber.restitution': r_eff})).run(300.0).metrics
    errors = []
    for k in (1e6, 1e8, 1e10):
        metrics = Simulator(base.with_overrides({'model.contact': contact,
                                                 'contact.stiffness': k})).run(300.0).metrics
        assert metrics.impacts_per_period == rigid.impacts_per_period
        errors.append([abs(metrics.a_ss / rigid.a_ss - 1.0),
                       abs(metrics.impact_speed_max / rigid.impact_speed_max - 1.0),
                       metrics.contact_duration_min])
    a_ss, speed, duration = np.array(errors).T
    # Both errors fall with the contact time, in proportion to it.
    assert np.all(np.diff(duration) < 0) and np.all(np.diff(a_ss) < 0)
    assert np.all(np.diff(speed) < 0)
    assert a_ss[-1] < 5e-5 and speed[-1] < 2e-5
    ratio = a_ss / duration
    assert ratio.max() < 1.3 * ratio.min()


# -- what is reported -------------------------------------------------------------------


def test_contacts_are_reported_like_impacts_and_make_the_metrics() -> None:
    p = Params({**SINGLE, 'model.contact': 'hunt_crossley', 'contact.stiffness': 1e9})
    result = Simulator(p).run(100.0)
    impacts = result.output.impacts
    assert len(impacts) == result.impacts > 10
    assert np.all(impacts.duration > 0) and np.all(impacts.force_max > 0)
    assert np.all(impacts.penetration_max > 0)
    m = result.metrics
    assert m.contact_force_max == impacts.force_max.max()
    assert m.penetration_max == impacts.penetration_max.max()
    assert m.contact_duration_min == impacts.duration[~impacts.contact_begins].min()
    assert m.impact_speed_max == pytest.approx(-impacts.v_before.min(), rel=1e-12)
    # Peak force against the penetration: k d_max^n bounds the elastic part from below.
    P = model.pack(p)
    assert np.all(impacts.force_max >= 1e9 * impacts.penetration_max ** 1.5 * (1 - 1e-12))
    assert P[model.P_CK] == 1e9
    # Rigid stops: NaN, in the rows and the metrics.
    rigid = Simulator(Params(SINGLE)).run(100.0)
    assert np.all(np.isnan(rigid.output.impacts.duration))
    assert all(math.isnan(getattr(rigid.metrics, name))
               for name in ('contact_force_max', 'contact_duration_min', 'penetration_max'))


def test_the_impacts_message_appends_the_contact_fields_and_reads_back() -> None:
    names = [f.name for f in records.IMPACT_FIELDS[:records.MESSAGE_FIELDS]]
    assert names == ['t', 'stop', 'v_before', 'v_after', 'impulse', 'energy_lost', 'x', 's',
                     'duration', 'force_max', 'penetration_max']
    p = Params({**SINGLE, 'model.contact': 'kelvin_voigt', 'contact.stiffness': 1e6})
    impacts = Simulator(p).advance_to(30.0).impacts
    messages = [e.message_values() for e in impacts]
    np.testing.assert_array_equal(messages, impacts.message_rows)
    back = records.impact_rows(messages)
    np.testing.assert_array_equal(back[:, :records.MESSAGE_FIELDS], impacts.message_rows)
    assert np.all(np.isnan(back[:, records.MESSAGE_FIELDS:]))
    # A log written before carries eight values: the contact fields are NaN.
    old = records.impact_rows([m[:records.MESSAGE_FIELDS_RIGID] for m in messages])
    assert np.all(np.isnan(old[:, records.E_DURATION]))
    np.testing.assert_array_equal(old[:, :8], impacts.message_rows[:, :8])


# -- at rest, lift-off, parameters ---------------------------------------------------------


@pytest.mark.parametrize('contact', ['hunt_crossley', 'kelvin_voigt'])
def test_resting_on_a_wall_lifts_off_and_flies_as_with_rigid_stops(contact: str) -> None:
    # At rest on the left wall, pressed by P0 sin(Omega t) for t < pi / Omega: the absorber
    # rests (persistent contact) until the force turns, and then meets the right wall at
    # the time of the rigid model's impact (in the structure's frame, y'' = -P0 sin).
    om, p0, gap = 1.5, 0.5, 1.0
    p = Params({'absorber.type': 'classical', 'structure.natural_frequency': 1e-7,
                'structure.damping': 0.0, 'excitation.frequency': om, 'absorber.gap': gap,
                'initial.state': [0.0, 0.0, -gap, 0.0], 'model.contact': contact, **TIGHT})
    sim = Simulator(p)
    sim.advance_to(0.999 * math.pi / om)
    assert sim.in_contact == 0
    out = sim.advance_to(20.0)

    def y(t: float) -> float:
        return -gap + p0 / om ** 2 * math.sin(om * t) + p0 / om * (t - math.pi / om)

    t_hit = optimize.brentq(lambda t: y(t) - gap, math.pi / om + 1e-3, 20.0, xtol=1e-14)
    assert abs(next(iter(out.impacts)).t - t_hit) < 1e-8


def test_contact_parameters_are_validated() -> None:
    for bad in ({'model.contact': 'soft'}, {'contact.stiffness': 0.0},
                {'contact.exponent': 0.5}, {'contact.damping_model': 'hunt'},
                {'model.contact': 'hunt_crossley', 'model.integrator': 'euler'},
                {'model.contact': 'kelvin_voigt', 'absorber.restitution': 0.0},
                {'model.contact': 'hunt_crossley', 'absorber.restitution': 0.0}):
        with pytest.raises(ConfigError):
            Params(bad)
    # Lankarani-Nikravesh stays finite at r = 0.
    Params({'model.contact': 'hunt_crossley', 'absorber.restitution': 0.0,
            'contact.damping_model': 'lankarani_nikravesh'})


def test_the_contact_model_is_structural_and_its_constants_can_change_while_running() -> None:
    p = Params({**SINGLE, 'model.contact': 'hunt_crossley', 'contact.stiffness': 1e8})
    sim = Simulator(p)
    sim.advance_to(10.0)
    with pytest.raises(ConfigError, match='model.contact'):
        sim.set_params(p.with_overrides({'model.contact': 'rigid'}))
    sim.set_params(p.with_overrides({'contact.stiffness': 1e10}))
    later = sim.advance_to(30.0).impacts
    # The stiffer contact is shorter: Hertz's duration scales as k^(-2/5).
    assert later.duration.max() < 0.2 * Simulator(p).advance_to(30.0).impacts.duration.min()


def test_parameters_change_during_a_contact_without_ending_it() -> None:
    p = Params({'absorber.type': 'double', 'model.contact': 'kelvin_voigt',
                'contact.stiffness': 1e4})
    sim = Simulator(p, sample_rate=1000)
    out = sim.advance_to(60.0)
    first = next(iter(out.impacts))
    sim = Simulator(p)
    sim.advance_to(first.t + 0.5 * first.duration)
    assert sim.in_contact is not None
    sim.set_params(p.with_overrides({'excitation.amplitude': 0.4}))
    assert sim.in_contact is not None
    with pytest.raises(ConfigError, match='cannot move'):
        sim.set_params(p.with_overrides({'absorber.clearance_angle': 0.12}))
    assert len(sim.advance_to(first.t + 2 * first.duration).impacts) == 1


def test_interpreted_path_gives_the_compiled_results_with_contacts() -> None:
    script = (
        'import json; from pendimpact_ros.core.params import Params;'
        'from pendimpact_ros.core.simulator import Simulator;'
        'out = [];'
        "[out.append(Simulator(Params({'model.contact': c, 'contact.stiffness': 1e8}))"
        '.advance_to(12.0).impacts.data.tolist()) for c in ("hunt_crossley", "kelvin_voigt")];'
        'print(json.dumps(out))')
    env = dict(os.environ, NUMBA_DISABLE_JIT='1')
    done = subprocess.run([sys.executable, '-c', script], env=env, capture_output=True,
                          text=True, check=True, timeout=600)
    interpreted = json.loads(done.stdout)
    for contact, rows in zip(('hunt_crossley', 'kelvin_voigt'), interpreted):
        compiled = Simulator(Params({'model.contact': contact, 'contact.stiffness': 1e8}))
        expected = compiled.advance_to(12.0).impacts.data
        assert len(rows) == len(expected) >= 2
        np.testing.assert_allclose(rows, expected, rtol=1e-9, atol=1e-12)

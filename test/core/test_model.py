"""The equations of motion and the impact law, against linear algebra and the paper."""

from __future__ import annotations

import math

import numpy as np
from pendimpact_ros.core import model
from pendimpact_ros.core.params import Params
import pytest

RNG = np.random.default_rng(7)


def _packed(**values: object) -> np.ndarray:
    return model.pack(Params({k.replace('__', '.'): v for k, v in values.items()}))


def _mass_matrix(P: np.ndarray, s: float, exact: bool) -> np.ndarray:
    """Write the mass matrix out from docs/physics.md, independently of model.mass_entries."""
    mu = P[model.P_MU]
    if P[model.P_KIND] == model.KIND_PENDULUM:
        ln = P[model.P_L]
        m11 = 1 + mu if exact else P[model.P_M11]
        return np.array([[m11, mu * ln * math.cos(s)], [mu * ln * math.cos(s), mu * ln * ln]])
    return np.array([[1 + mu, mu], [mu, mu]])


def _forces(P: np.ndarray, x: float, xd: float, s: float, sd: float, th: float) -> np.ndarray:
    q1 = (-P[model.P_LAM2] * x - P[model.P_B] * xd + P[model.P_P0] * math.sin(th)
          + P[model.P_F])
    if P[model.P_KIND] == model.KIND_PENDULUM:
        mu, ln, g = P[model.P_MU], P[model.P_L], P[model.P_G]
        return np.array([q1 + mu * ln * sd * sd * math.sin(s), -mu * g * ln * math.sin(s)])
    return np.array([q1, 0.0])


CASES: dict[str, dict[str, object]] = {
    'single exact': {'absorber__type': 'single'},
    'single paper': {'absorber__type': 'single', 'model__formulation': 'paper'},
    'double exact heavy': {'absorber__type': 'double', 'absorber__mass_ratio': 2.0},
    'classical': {'absorber__type': 'classical', 'absorber__mass_ratio': 0.3},
}


@pytest.mark.parametrize('case', CASES)
def test_free_accelerations_solve_m_qdd_equals_q(case: str) -> None:
    P = _packed(**CASES[case])
    model.set_external_force(P, 0.3)
    exact = case.endswith('exact') or case.endswith('heavy') or case == 'classical'
    for _ in range(50):
        x, xd, s, sd, th = RNG.uniform(-1, 1, 5)
        got = np.array(model.accel_free(P, x, xd, s, sd, th))
        want = np.linalg.solve(_mass_matrix(P, s, exact), _forces(P, x, xd, s, sd, th))
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-13)


def test_paper_formulation_is_the_papers_eq_5() -> None:
    # x'' + b x' + lam^2 x = mu phi'^2 l sin phi - mu phi'' l cos phi + p0 sin theta and
    # phi'' + omega^2 sin phi = -x'' cos phi / l.
    P = _packed(absorber__type='single', model__formulation='paper')
    lam2, b, p0 = P[model.P_LAM2], P[model.P_B], P[model.P_P0]
    mu, ln, g = P[model.P_MU], P[model.P_L], P[model.P_G]
    for _ in range(50):
        x, xd, s, sd, th = RNG.uniform(-1, 1, 5)
        xdd, sdd = model.accel_free(P, x, xd, s, sd, th)
        lhs1 = xdd + b * xd + lam2 * x
        rhs1 = mu * sd ** 2 * ln * math.sin(s) - mu * sdd * ln * math.cos(s) + p0 * math.sin(th)
        assert lhs1 == pytest.approx(rhs1, abs=1e-12)
        assert sdd + (g / ln) * math.sin(s) == pytest.approx(-xdd * math.cos(s) / ln, abs=1e-12)


def test_classical_free_flight_is_the_papers_eq_8() -> None:
    P = _packed(absorber__type='classical')
    for _ in range(20):
        x, xd, s, sd, th = RNG.uniform(-1, 1, 5)
        xdd, ydd = model.accel_free(P, x, xd, s, sd, th)
        assert xdd == pytest.approx(model.structure_force(P, x, xd, th), abs=1e-14)
        assert ydd == pytest.approx(-xdd, abs=1e-14)


def _newton(P: np.ndarray, qd: np.ndarray, s: float, j: int, r: float) -> np.ndarray:
    """q'+ = q'- - (1 + r) (w . q'-) M^-1 w / (w^T M^-1 w), written out with numpy."""
    w = np.array([0.0, P[model.P_STOP_SIGN + 2 * j]])
    Minv_w = np.linalg.solve(_mass_matrix(P, s, True), w)
    return np.asarray(qd - (1 + r) * (w @ qd) * Minv_w / (w @ Minv_w))


@pytest.mark.parametrize('case', CASES)
def test_impact_law_momentum_restitution_and_loss(case: str) -> None:
    P = _packed(**CASES[case])
    for j in range(int(P[model.P_NSTOPS])):
        s = P[model.P_STOP_POS + 2 * j]
        sign = P[model.P_STOP_SIGN + 2 * j]
        M = _mass_matrix(P, s, True)
        for r in (0.0, 0.3, 0.6, 1.0):
            xd = RNG.uniform(-2, 2)
            sd = -sign * RNG.uniform(0.01, 2)     # approaching the stop
            xd_a, sd_a, impulse = model.impact_velocities(P, xd, s, sd, j, r)
            np.testing.assert_allclose([xd_a, sd_a], _newton(P, np.array([xd, sd]), s, j, r),
                                       rtol=1e-13, atol=1e-15)
            # Momentum (first row of M q') is kept; the normal velocity is reversed by r.
            assert (M @ [xd_a, sd_a])[0] == pytest.approx((M @ [xd, sd])[0], rel=1e-13)
            assert sign * sd_a == pytest.approx(-r * sign * sd, rel=1e-13)
            # Energy lost: 1/2 (1 - r^2) (w.q')^2 / (w^T M^-1 w).
            w = np.array([0.0, sign])
            wMw = w @ np.linalg.solve(M, w)
            lost = 0.5 * np.array([xd, sd]) @ M @ [xd, sd] - 0.5 * np.array(
                [xd_a, sd_a]) @ M @ [xd_a, sd_a]
            assert lost == pytest.approx(0.5 * (1 - r * r) * (w @ [xd, sd]) ** 2 / wMw,
                                         rel=1e-10)
            assert impulse == pytest.approx((1 + r) * abs(sd) / wMw, rel=1e-12)


def test_impact_law_at_the_vertical_is_the_papers_eq_6() -> None:
    """v1 = v01 + l phi' mu (1 + r)/(1 + mu); v2 = v01 + l phi' (mu - r)/(1 + mu)."""
    P = _packed(absorber__type='single')
    mu, ln, r = P[model.P_MU], P[model.P_L], P[model.P_R]
    v01, phid = 0.7, -0.4
    xd_a, sd_a, _ = model.impact_velocities(P, v01, 0.0, phid, 0, r)
    assert xd_a == pytest.approx(v01 + ln * phid * mu * (1 + r) / (1 + mu), rel=1e-14)
    assert xd_a + ln * sd_a == pytest.approx(v01 + ln * phid * (mu - r) / (1 + mu), rel=1e-14)


def test_classical_impact_law_is_the_papers_eq_9() -> None:
    P = _packed(absorber__type='classical')
    mu, r = P[model.P_MU], P[model.P_R]
    xd, yd = 0.2, 0.9                    # moving right, onto the right wall (stop 1)
    xd_a, yd_a, _ = model.impact_velocities(P, xd, 1.0, yd, 1, r)
    assert xd_a == pytest.approx(xd + yd * mu * (1 + r) / (1 + mu), rel=1e-14)
    assert xd_a + yd_a == pytest.approx(xd + yd * (mu - r) / (1 + mu), rel=1e-14)


def test_energies_and_momentum() -> None:
    P = _packed(absorber__type='double')
    mu, ln, g, lam2 = P[model.P_MU], P[model.P_L], P[model.P_G], P[model.P_LAM2]
    for _ in range(20):
        x, xd, s, sd = RNG.uniform(-1, 1, 4)
        M = _mass_matrix(P, s, True)
        assert model.kinetic_energy(P, xd, s, sd) == pytest.approx(
            0.5 * np.array([xd, sd]) @ M @ [xd, sd], rel=1e-13)
        assert model.potential_energy(P, x, s) == pytest.approx(
            0.5 * lam2 * x * x + mu * g * ln * (1 - math.cos(s)), rel=1e-13)
        assert model.momentum(P, xd, s, sd) == pytest.approx((M @ [xd, sd])[0], rel=1e-13)


def test_contact_force_is_minus_the_free_normal_acceleration_times_the_normal_mass() -> None:
    # At rest on a stop, lambda = -(w^T M^-1 Q) / (w^T M^-1 w): compressive exactly when the
    # free motion would press into the stop.
    for case in ('double exact heavy', 'classical', 'single exact'):
        P = _packed(**CASES[case])
        for j in range(int(P[model.P_NSTOPS])):
            s = P[model.P_STOP_POS + 2 * j]
            for _ in range(10):
                x, xd, th = RNG.uniform(-1, 1, 3)
                an = model.normal_accel_free(P, x, xd, s, 0.0, j, th)
                lam = model.contact_force(P, x, xd, j, th)
                assert lam == pytest.approx(-an / model.inverse_normal_mass(P, s), rel=1e-10,
                                            abs=1e-14)

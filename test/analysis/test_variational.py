"""The pieces of the linearisation against independent computations of the same things."""

from __future__ import annotations

import math

import numpy as np
from pendimpact_ros.analysis import variational as var
from pendimpact_ros.core import model
from pendimpact_ros.core.params import Params
import pytest
from scipy.linalg import expm as scipy_expm


def packed(**values: object) -> np.ndarray:
    return model.pack(Params(dict(values)))


@pytest.mark.parametrize('formulation', ['exact', 'paper'])
def test_pendulum_jacobian_is_the_derivative_of_the_models_accelerations(
        formulation: str) -> None:
    P = packed(**{'absorber.type': 'double', 'model.formulation': formulation,
                  'absorber.mass_ratio': 0.3, 'absorber.clearance_angle': 0.8})
    z = np.array([0.3, -0.7, 0.45, 1.3])
    theta = 0.9
    f, A = var.pendulum_flow(P, z, theta)
    assert np.allclose(f, var.free_field(P, z, theta), rtol=1e-14, atol=1e-14)
    for i in range(4):
        step = np.zeros(4)
        step[i] = 1e-6
        numeric = (var.free_field(P, z + step, theta)
                   - var.free_field(P, z - step, theta)) / 2e-6
        assert np.allclose(A[:, i], numeric, rtol=1e-7, atol=1e-8), i


@pytest.mark.parametrize('kind, contact', [('none', False), ('classical', False),
                                           ('classical', True), ('single', True)])
def test_linear_generators_reproduce_the_models_vector_fields(kind: str,
                                                              contact: bool) -> None:
    P = packed(**{'absorber.type': kind, 'excitation.frequency': 1.3})
    P[model.P_F] = 0.2
    G = var.linear_generator(P, contact=contact)
    theta = 2.1
    z = np.array([0.4, -0.2, 0.0 if contact or kind == 'none' else 0.3,
                  0.0 if contact or kind == 'none' else 0.5])
    field = var.contact_field(P, z, theta) if contact else var.free_field(P, z, theta)
    u = var.augment(z, theta)
    du = G @ u
    assert np.allclose(du[:4], field, rtol=1e-14, atol=1e-14)
    # The phase part turns at Omega.
    assert du[4] == pytest.approx(1.3 * math.cos(theta))
    assert du[5] == pytest.approx(-1.3 * math.sin(theta))


def test_the_pendulum_flight_has_no_linear_generator() -> None:
    with pytest.raises(ValueError):
        var.linear_generator(packed(), contact=False)


@pytest.mark.parametrize('scale', [1e-3, 0.5, 4.0, 60.0])
def test_expm_agrees_with_scipy(scale: float) -> None:
    rng = np.random.default_rng(7)
    A = rng.standard_normal((7, 7)) * scale
    reference = scipy_expm(A)
    assert np.max(np.abs(var.expm(A) - reference)) <= 1e-12 * np.max(np.abs(reference))


def test_saltation_of_an_impact_carries_the_flow_and_the_impact_law() -> None:
    # The double stop at +alpha (its m12 = mu l cos(alpha) depends on s). A perturbation
    # along the flow only moves the impact in time, so S f- = f+.
    P = packed(**{'absorber.type': 'double'})
    alpha = 0.1
    before = np.array([0.2, 0.3, alpha, 0.8])
    xd, sd, _ = model.impact_velocities(P, before[1], alpha, before[3], 1, 0.6)
    after = np.array([0.2, xd, alpha, sd])
    theta = 0.4
    S = var.impact_saltation(P, theta, before, after, contact_after=False)
    assert np.allclose(S @ var.free_field(P, before, theta), var.free_field(P, after, theta),
                       rtol=1e-12, atol=1e-12)
    # A perturbation within the stop's surface (dx, dx', ds/dt) goes through the impact
    # law: its columns are the law's derivatives.
    for i in (0, 1, 3):
        step = np.zeros(4)
        step[i] = 1e-7
        moved = before + step
        xd_m, sd_m, _ = model.impact_velocities(P, moved[1], alpha, moved[3], 1, 0.6)
        change = (np.array([moved[0], xd_m, alpha, sd_m]) - after) / 1e-7
        # Only the part the saltation term does not add (column 2) is the plain law.
        assert np.allclose(S[:, i], change, rtol=1e-6, atol=1e-6), i

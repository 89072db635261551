"""
The root finder of the integrator's events, against polynomials with known roots.

Every polynomial here is built from its roots (numpy's polyfromroots), so the answer is
known before the finder runs. How close a computed root must be follows from the
conditioning: a value of c can be evaluated only to about 2 n u sum |c_i| |x|^i
(Horner's scheme in double precision), so a root of multiplicity m is determined only
to (that error m! / |c^(m)(r)|)^(1/m); the tolerances are a small multiple of it.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
from pendimpact_ros.core.integrator import roots
import pytest

FloatArray = npt.NDArray[np.float64]
U = np.finfo(float).eps / 2          # unit round-off


def from_roots(real: list[float], *, complex_pairs: tuple[tuple[float, float], ...] = (),
               scale: float = 1.0) -> FloatArray:
    """Coefficients, in increasing powers, of scale prod (x - r) prod ((x - a)^2 + b^2)."""
    c = np.polynomial.polynomial.polyfromroots(real) if real else np.ones(1)
    for a, b in complex_pairs:
        c = np.polynomial.polynomial.polymul(c, [a * a + b * b, -2.0 * a, 1.0])
    return np.asarray(c * scale, dtype=float)


def tolerance(c: FloatArray, root: float, multiplicity: int = 1) -> float:
    """How far a computed root of c may lie from ``root``: 8 times its conditioning."""
    n = len(c) - 1
    powers = np.abs(root) ** np.arange(n + 1)
    noise = 2 * n * U * float(np.sum(np.abs(c) * powers))
    derivative = np.polynomial.polynomial.polyder(c, multiplicity)
    slope = abs(float(np.polynomial.polynomial.polyval(root, derivative)))
    spread = (noise * math.factorial(multiplicity) / slope) ** (1.0 / multiplicity)
    return 8 * spread + 4 * U


def all_roots(c: FloatArray) -> list[float]:
    """Return what roots_in_unit finds in (0, 1)."""
    n = len(c) - 1
    out = np.zeros(max(n, 1))
    count = roots.roots_in_unit(c, n, out)
    return [float(v) for v in out[:count]]


def first_root(c: FloatArray) -> float:
    """Return what first_descent_root finds on [0, 1] (-1: none)."""
    return float(roots.first_descent_root(c, len(c) - 1))


# -- all the roots in (0, 1) ----------------------------------------------------------


@pytest.mark.parametrize('real, pairs', [
    ([0.5], ()),
    ([0.1, 0.35, 0.8], ()),
    ([-0.5, 0.2, 0.6, 1.7], ()),
    ([0.05, 0.15, 0.3, 0.45, 0.6, 0.8, 0.95], ()),      # degree 7, like the extension
    ([0.25, 0.9], ((0.5, 0.1), (-1.0, 2.0))),           # complex pairs: no real roots
    ([1.5, -0.2], ((0.4, 1e-3),)),                      # a near miss: none inside
], ids=str)
def test_simple_roots_are_all_found_in_order(real: list[float],
                                             pairs: tuple[tuple[float, float], ...]) -> None:
    for scale in (1.0, -3e-4):
        c = from_roots(real, complex_pairs=pairs, scale=scale)
        expected = sorted(r for r in real if 0.0 < r < 1.0)
        found = all_roots(c)
        assert len(found) == len(expected), (found, expected)
        for got, want in zip(found, expected):
            assert abs(got - want) <= tolerance(c, want), (got, want)


def test_random_polynomials_of_the_extension_degree() -> None:
    rng = np.random.default_rng(20240611)
    for _ in range(200):
        inside = rng.uniform(0.0, 1.0, size=rng.integers(0, 5))
        outside = rng.uniform(1.2, 3.0, size=rng.integers(0, 3)) * rng.choice([-1.0, 1.0])
        real = [*inside.tolist(), *outside.tolist()]
        pairs = tuple((float(rng.uniform(-1, 2)), float(rng.uniform(0.05, 1.0)))
                      for _ in range((7 - len(real)) // 2))
        c = from_roots(real, complex_pairs=pairs, scale=float(rng.uniform(-2, 2)))
        expected = sorted(inside.tolist())
        found = all_roots(c)
        # Roots closer together than their conditioning can merge: only well-separated
        # sets are asked to come out one by one.
        gaps = np.diff([0.0, *expected, 1.0])
        if len(expected) > 1 and gaps.min() < 1e-6:
            continue
        assert len(found) == len(expected), (found, expected, c)
        for got, want in zip(found, expected):
            assert abs(got - want) <= tolerance(c, want), (got, want, c)


def test_roots_at_the_ends_are_not_inside() -> None:
    # (0, 1) is open: a root at 0 or at 1 exactly is not reported, the others are.
    c = from_roots([0.0, 0.5, 1.0])
    assert all_roots(c) == [pytest.approx(0.5, abs=tolerance(c, 0.5))]
    assert all_roots(from_roots([0.0, 1.0])) == []
    near = from_roots([1e-9, 1.0 - 1e-9])
    found = all_roots(near)
    assert len(found) == 2
    assert abs(found[0] - 1e-9) <= tolerance(near, 1e-9)
    assert abs(found[1] - (1.0 - 1e-9)) <= tolerance(near, 1.0 - 1e-9)


def test_double_and_triple_roots() -> None:
    # A double root is a tangency: under round-off it shows as no root, one, or two
    # close ones, all within its conditioning (the square root of the evaluation
    # error). Where the critical point is computed exactly and c vanishes there
    # exactly (dyadic roots, exact coefficients), it is one root, exact.
    assert all_roots(from_roots([0.5, 0.5])) == [0.5]
    assert all_roots(from_roots([0.75, 0.75], scale=2.0)) == [0.75]
    c = from_roots([0.25, 0.5, 0.5])
    found = all_roots(c)
    assert abs(found[0] - 0.25) <= tolerance(c, 0.25)
    assert 1 <= len(found) <= 3, found
    assert all(abs(f - 0.5) <= tolerance(c, 0.5, multiplicity=2) for f in found[1:]), found
    # A triple root changes sign: found once, to the cube root of the evaluation error.
    c = from_roots([0.4, 0.4, 0.4, 0.9])
    found = all_roots(c)
    assert len(found) == 2
    assert abs(found[0] - 0.4) <= tolerance(c, 0.4, multiplicity=3)
    assert abs(found[1] - 0.9) <= tolerance(c, 0.9)
    # Two roots 2e-7 apart, a graze that has just become a crossing, are two roots.
    c = from_roots([0.3 - 1e-7, 0.3 + 1e-7, 0.8])
    found = all_roots(c)
    assert len(found) == 3
    for got, want in zip(found, [0.3 - 1e-7, 0.3 + 1e-7, 0.8]):
        assert abs(got - want) <= tolerance(c, want)


# -- the first descent to zero: what locates an impact --------------------------------


def test_a_crossing_is_found_where_the_gap_closes() -> None:
    c = from_roots([0.37, 1.6], scale=1.0)       # positive at 0, negative at 1
    assert c[0] > 0 and np.polynomial.polynomial.polyval(1.0, c) < 0
    got = first_root(c)
    assert abs(got - 0.37) <= tolerance(c, 0.37)
    # Never before the crossing: the located event is where the gap is already <= 0.
    assert np.polynomial.polynomial.polyval(got, c) <= 0.0
    # A gap that stays open gives -1, whether its ends look alike or not.
    assert first_root(from_roots([], complex_pairs=((0.5, 0.2),))) == -1.0
    assert first_root(from_roots([1.3, 2.0])) == -1.0


@pytest.mark.parametrize('real, pairs, first', [
    ([0.40, 0.42], (), 0.40),                              # a parabola through zero
    ([0.61, 0.62, -0.5], ((0.2, 0.1), (0.9, 0.15)), 0.61),  # degree 7
    ([0.3, 0.31, 0.7, 0.71], (), 0.3),                      # two dips: the first one
    ([0.5 - 1e-7, 0.5 + 1e-7], (), 0.5 - 1e-7),             # 1e-14 deep, 2e-7 wide
    ([0.999, 0.9995], ((0.0, 1.0),), 0.999),                # just before the end
    ([1e-3, 2e-3], ((0.5, 0.3),), 1e-3),                    # just after the start
], ids=str)
def test_a_graze_inside_the_step_is_found(real: list[float],
                                          pairs: tuple[tuple[float, float], ...],
                                          first: float) -> None:
    # The gap dips below zero and comes back between two ends where it is positive: no
    # sign change at the ends, so only the values at the critical points reveal it.
    c = from_roots(real, complex_pairs=pairs)
    assert c[0] > 0 and np.polynomial.polynomial.polyval(1.0, c) > 0
    got = first_root(c)
    assert abs(got - first) <= tolerance(c, first), (got, first)
    assert np.polynomial.polynomial.polyval(got, c) <= 0.0


def test_a_near_graze_that_stays_open_is_no_event() -> None:
    # The same shapes lifted clear of zero: the critical values are positive.
    assert first_root(from_roots([], complex_pairs=((0.41, 1e-2),))) == -1.0
    assert first_root(from_roots([-0.5], complex_pairs=((0.3, 1e-6), (0.9, 0.1)))) == -1.0


def test_the_ends_of_the_step() -> None:
    # Closed at the start: the event is at the start. Closing exactly at the end: the end.
    assert first_root(from_roots([0.0, 2.0])) == 0.0
    assert first_root(from_roots([0.0, 0.5])) == 0.0
    assert first_root(-from_roots([-1.0, 1.0])) == pytest.approx(1.0, abs=4 * U)
    # Touching zero at the end: where the computed value first reaches zero, which a
    # double root leaves uncertain by the square root of the evaluation error.
    tangent = from_roots([1.0, 1.0])
    assert abs(first_root(tangent) - 1.0) <= tolerance(tangent, 1.0, multiplicity=2)
    # A tangency at zero inside the step is found, to its conditioning.
    touch = from_roots([0.5, 0.5])
    assert abs(first_root(touch) - 0.5) <= tolerance(touch, 0.5, multiplicity=2)

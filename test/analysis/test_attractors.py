"""Attractors: grouping, mirror-image twins, a neutral family, reruns end where they said."""

from __future__ import annotations

import math

from helpers.files import CONFIG
import numpy as np
from pendimpact_ros.analysis import attractors as att
from pendimpact_ros.analysis import stroboscopic as strobo
from pendimpact_ros.core.errors import ConfigError
from pendimpact_ros.core.params import load
from pendimpact_ros.sweep import backends
import pytest

CLASSICAL = CONFIG / 'paper_classical.yaml'


def ending(strobe: list[list[float]], period: int, impacts: float = 1.0) -> strobo.Ending:
    return strobo.Ending(1.0, 1.0, impacts, 0.0, period, np.array(strobe), np.empty(0),
                         np.empty(0), 100)


def test_grouping_by_cycles_not_by_amplitude() -> None:
    a, b = [0.1, 1.0, 0.2, 0.3], [0.5, -1.0, 0.1, 0.2]
    endings = [
        ending([a, b, a, b], 2), ending([b, a, b, a], 2),       # one cycle, either phase
        ending([a, a, a, a], 1),                                # same a_ss, other motion
        ending([[0.0, 0.5, 0.3, 0.0]] * 2, 1, impacts=0.0),     # floating at s = 0.3
        ending([[0.0, 0.5, -0.4, 0.0]] * 2, 1, impacts=0.0),    # ... and at s = -0.4
    ]
    labels, found = att.group(endings, np.zeros((5, 4)), 1.0)
    assert labels[0] == labels[1] and labels[3] == labels[4]
    assert len(set(labels.tolist())) == 3 and len(found) == 3
    assert sorted(a.share for a in found) == pytest.approx([0.2, 0.4, 0.4])
    assert [a.neutral for a in found if a.impacts_per_period == 0.0] == [True]


def test_runs_on_either_side_of_the_period_test_near_a_doubling_are_one_attractor() -> None:
    a = np.array([0.1, 1.0, 0.2, 0.3])
    split = np.array([2e-5, 0.0, 0.0, 0.0])      # above the period test's 1e-5 of 0.1
    doubled = ending([a + split, a - split] * 2, 2)
    endings = [ending([a] * 4, 1), doubled, doubled, ending([a + 0.1] * 4, 1)]
    labels, found = att.group(endings, np.arange(16.0).reshape(4, 4), 1.0)
    assert labels.tolist() == [0, 0, 0, 1]
    # The group is of the period most of its runs have, its initial state one of theirs.
    assert found[0].period == 2 and list(found[0].initial_state) == [4.0, 5.0, 6.0, 7.0]
    assert found[0].share == 0.75


def test_mirror_image_attractors_and_reruns_from_their_basins() -> None:
    # At Omega = 1.2 the classical absorber hits each wall once per period in one of two
    # motions, mirror images of each other: the walls are symmetric, so each impact of
    # one happens half a period after the mirrored impact of the other, as fast.
    params = load(CLASSICAL, ['excitation.frequency=1.2'])
    grid = att.default_grid(params, 6)
    att.warm_up(params)
    with backends.open_executor(jobs=2) as pool:
        basins = att.find_attractors(params, grid, executor=pool)
    assert len(basins.attractors) == 2 and np.all(basins.labels >= 0)
    one, other = basins.attractors
    assert one.share + other.share == pytest.approx(1.0)
    for a in basins.attractors:
        assert a.period == 1 and a.impacts_per_period == 2.0
    assert one.a_ss == pytest.approx(other.a_ss, rel=1e-7)
    mirrored = np.sort(np.mod(one.ending.impact_phases[:2] + math.pi, 2 * math.pi))
    assert np.allclose(mirrored, np.sort(other.ending.impact_phases[:2]), atol=1e-6)
    assert np.allclose(one.ending.impact_speeds, other.ending.impact_speeds[0], rtol=1e-7)
    # A run from any cell of a basin, twice as long, ends on that basin's attractor.
    states = grid.states().reshape(-1, 4)
    for index, a in enumerate(basins.attractors):
        cell = int(np.nonzero(basins.labels.ravel() == index)[0][-1])
        rerun = strobo.settle(params, states[cell], 400, 20)
        assert np.allclose(rerun.state, a.state, rtol=1e-6, atol=1e-7)


def test_the_floating_impactor_is_one_neutral_family() -> None:
    # Released at rest relative to the main mass, the impactor does not move in space
    # and never reaches a wall: every offset is a motion of its own, one family.
    params = load(CLASSICAL, ['excitation.frequency=1.0'])
    grid = att.parse_grid(params, 4, ['s=-0.3:0.3', 'x=-0.05:0.05'])
    basins = att.find_attractors(params, grid, settle_periods=100, steady_periods=10)
    assert len(basins.attractors) == 1
    family = basins.attractors[0]
    assert family.neutral and family.share == 1.0 and family.impacts_per_period == 0.0
    offsets = [e.state[2] + e.state[0] for e in basins.endings]   # y + x: fixed in space
    starts = grid.states().reshape(-1, 4)
    assert np.allclose(offsets, starts[:, 2] + starts[:, 0], atol=1e-9)


def test_the_period_2_orbit_is_a_period_2_attractor() -> None:
    params = load(CONFIG / 'paper_double.yaml')
    basins = att.find_attractors(params, att.default_grid(params, 3))
    assert basins.attractors and all(a.period == 2 for a in basins.attractors)
    x = basins.attractors[0].ending.strobe[:, 0]
    assert np.all(np.abs(x[2:] - x[:-2]) < 1e-6) and np.all(np.abs(np.diff(x)) > 1e-3)


@pytest.mark.parametrize('over, words', [
    (['s=0:1'], 'give it twice'),
    (['s=0:1', 's=0:2'], 'given twice'),
    (['q=0:1', 's=0:1'], 'NAME one of x, xd, s, sd'),
    (['s=1:0', 'sd=0:1'], 'finite LO < HI'),
    (['s=-1:1', 'sd=0:1'], 'the single stop needs'),
])
def test_bad_grids_are_refused(over: list[str], words: str) -> None:
    with pytest.raises(ConfigError, match=words):
        att.parse_grid(load(CONFIG / 'paper_single.yaml'), 8, over)


def test_the_default_grids_span_the_admissible_states() -> None:
    for config, low, high in (('paper_single.yaml', 0.0, 2 * math.pi),
                              ('paper_double.yaml', -0.1, 0.1),
                              ('paper_classical.yaml', -1.0, 1.0)):
        grid = att.default_grid(load(CONFIG / config), 5)
        assert grid.axes == ('s', 'sd')
        assert grid.ranges[0] == pytest.approx((low, high))
    with pytest.raises(ConfigError, match='grid 1 is invalid'):
        att.parse_grid(load(CLASSICAL), 1, [])

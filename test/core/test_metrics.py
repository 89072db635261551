"""The metrics: the same definitions from exact extrema and from sampled data."""

from __future__ import annotations

import math

import numpy as np
from pendimpact_ros.core.metrics import (
    bare_amplitude, compute_metrics, METRIC_DESCRIPTIONS, METRIC_NAMES, METRIC_UNITS,
    RunExtrema, SeriesExtrema,
)
from pendimpact_ros.core.params import Params
from pendimpact_ros.core.simulator import Simulator
import pytest


def test_names_units_and_descriptions_cover_every_metric() -> None:
    assert set(METRIC_UNITS) == set(METRIC_NAMES) == set(METRIC_DESCRIPTIONS)
    assert METRIC_NAMES[:2] == ('a_max', 'a_ss')


def test_bare_amplitude_closed_form() -> None:
    assert bare_amplitude(Params()) == pytest.approx(0.5 / 0.15)
    p = Params({'excitation.frequency': 1.0, 'structure.mass': 2.0})
    # p0 = P0 / m1 = 0.25: 0.25 / sqrt((2.25 - 1)^2 + 0.1^2)
    assert bare_amplitude(p) == pytest.approx(0.25 / math.hypot(1.25, 0.1))


def test_compute_metrics_from_extrema() -> None:
    extrema = RunExtrema(x_abs_max=2.0, window_x_min=-1.5, window_x_max=1.0, window_impacts=30,
                         window_periods=20.0, impact_speed_max=4.0, window_damping_loss=10.0,
                         window_impact_loss=5.0)
    m = compute_metrics(extrema, Params())
    assert m.a_ss == 1.25 and m.a_max == 2.0 and m.impacts_per_period == 1.5
    assert m.suppression == pytest.approx(1.25 / (0.5 / 0.15))
    assert m.damping_loss_per_period == 0.5 and m.impact_loss_per_period == 0.25
    assert list(m.to_dict()) == list(METRIC_NAMES)


@pytest.mark.parametrize('values', [{}, {'absorber.type': 'double'},
                                    {'absorber.type': 'classical'}])
def test_sampled_metrics_agree_with_the_exact_ones(values: dict[str, object]) -> None:
    # What a consumer of the published topics computes with SeriesExtrema tends to what the
    # engine finds on its continuous extension as the sample rate grows.
    p = Params(values)
    duration, periods = 200.0, 10
    exact = Simulator(p).run(duration, steady_periods=periods)
    sim = Simulator(p, sample_rate=1000)
    out = sim.advance_to(duration)
    start = duration - periods * p.excitation_period
    series = SeriesExtrema(start, duration, p.excitation_period)
    half = len(out.samples) // 2
    for part in (slice(0, half), slice(half, None)):     # fed in chunks, as topics arrive
        s = out.samples
        series.add_samples(s.t[part], s.x[part], s.loss_damping[part], s.loss_impact[part])
    series.add_impacts(out.impacts.t, out.impacts.v_before)
    sampled = compute_metrics(series.result(), p)
    # x moves at most |v| dt between samples: 1 ms at ~5 m/s bounds the sampling error.
    for name in ('a_max', 'a_ss'):
        assert getattr(sampled, name) == pytest.approx(getattr(exact.metrics, name), abs=5e-6)
    assert sampled.impacts_per_period == exact.metrics.impacts_per_period
    assert sampled.impact_speed_max == pytest.approx(exact.metrics.impact_speed_max, rel=1e-9)
    for name in ('damping_loss_per_period', 'impact_loss_per_period'):
        assert getattr(sampled, name) == pytest.approx(getattr(exact.metrics, name),
                                                       rel=1e-3, abs=1e-9)
    assert np.all(np.diff(out.samples.loss_impact) >= 0)

"""The pieces of a sweep file, used on their own as other files in its style use them."""

from __future__ import annotations

from pathlib import Path
import textwrap

from helpers.files import SINGLE, write
from pendimpact_ros.core.errors import ConfigError
from pendimpact_ros.core.params import read_param_file, yaml_load
from pendimpact_ros.sweep.schema import Axis, check_keys, grid, load_sweep, parse_axes
from pendimpact_ros.sweep.schema import parse_axis, parse_base, parse_bounds, parse_duration
from pendimpact_ros.sweep.schema import parse_parameters, parse_range, parse_sets
from pendimpact_ros.sweep.schema import parse_steady_periods
import pytest


def test_axes_give_the_values_of_the_sweep_they_come_from(tmp_path: Path) -> None:
    # An optimizer's `over:` is a sweep file's `vary:` under another key: the same
    # mapping must give the same values, and their grid the sweep's runs in its order.
    vary = textwrap.dedent("""\
        excitation.frequency: {start: 1.3, stop: 1.7, num: 5}
        absorber.mass_ratio: {start: 0.01, stop: 0.1, num: 3, spacing: log}
        absorber.type: [single, double]
        """)
    sweep = load_sweep(write(tmp_path, 'vary:\n' + textwrap.indent(vary, '  ')))
    axes = parse_axes(yaml_load(vary), 'design.yaml: ', key='over')
    assert list(axes) == list(sweep.columns)
    points = grid(axes)
    assert len(points) == len(sweep) == 5 * 3 * 2
    assert [tuple(point.values()) for point in points] == [run.values for run in sweep.runs]
    assert axes['absorber.mass_ratio'].log and not axes['excitation.frequency'].log
    assert {name for name, axis in axes.items() if axis.log} == sweep.log_columns
    # The grid's last axis varies fastest.
    assert [p['absorber.type'] for p in points[:4]] == ['single', 'double'] * 2


def test_an_axis_from_a_range_or_a_list() -> None:
    where = 'f.yaml: over.excitation.frequency: '
    linear = parse_axis('excitation.frequency', {'start': 1, 'stop': 2, 'num': 5}, where)
    assert linear == Axis('excitation.frequency', (1.0, 1.25, 1.5, 1.75, 2.0), False)
    assert parse_range({'start': 1, 'stop': 2, 'num': 5}, 'excitation.frequency',
                       where) == list(linear.values)
    listed = parse_axis('excitation.frequency', [2, 1.5], where)
    # The list keeps its order, its integers become the float parameter's floats.
    assert listed.values == (2.0, 1.5) and all(isinstance(v, float) for v in listed.values)
    # A list parameter takes a list of lists; a single list is one value, for `set`.
    states = parse_axis('initial.state', [[0, 0, 0.1, 0], [0, 0, 0.2, 0]], where)
    assert states.values == ((0.0, 0.0, 0.1, 0.0), (0.0, 0.0, 0.2, 0.0))
    with pytest.raises(ConfigError, match='a single value belongs in `set`'):
        parse_axis('initial.state', [0, 0, 0.1, 0], where)


@pytest.mark.parametrize('mapping, words', [
    ({'excitation.frequncy': [1.0]},
     ['f.yaml: over.excitation.frequncy: unknown parameter', 'over takes dotted names']),
    ({'excitation.frequency': {'start': 1, 'stop': 2, 'num': 0}},
     ['f.yaml: over.excitation.frequency: num: 0 is invalid']),
    ({'excitation.frequency': [1.0, 1.0]},
     ['f.yaml: over.excitation.frequency: the value 1.0 is given more than once']),
    ({'sim.publish_rate': [10.0, 20.0]},
     ['f.yaml: over.sim.publish_rate: sim.publish_rate belongs to the node']),
    ({'absorber.restitution': [0.5]},
     ['f.yaml: over.absorber.restitution: absorber.restitution is both in `set` and in '
      '`over`']),
    ({}, ['f.yaml: over: expected a mapping of parameter names']),
])
def test_axes_refuse_with_their_own_key(mapping: dict[str, object], words: list[str]) -> None:
    with pytest.raises(ConfigError) as caught:
        parse_axes(mapping, 'f.yaml: ', key='over', fixed={'absorber.restitution'})
    for word in words:
        assert word in str(caught.value), str(caught.value)


def test_bounds_of_a_design_variable() -> None:
    where = 'd.yaml: vary.absorber.mass_ratio: '
    assert parse_bounds('absorber.mass_ratio', [0.02, 0.1], where) == (0.02, 0.1)
    assert parse_bounds('absorber.pendulum_frequency', (0.4, 2), where) == (0.4, 2.0)
    refused = [
        ('absorber.mass_ratio', [0.1, 0.02], 'the bounds [0.1, 0.02] are invalid'),
        ('absorber.mass_ratio', [0.1], 'expected bounds [low, high]'),
        ('absorber.mass_ratio', {'start': 0.1, 'stop': 0.2}, 'expected bounds [low, high]'),
        ('absorber.mass_ratio', [0.02, 'big'], "high: 'big' is invalid"),
        ('absorber.restitution', [0.5, 1.5], 'high: absorber.restitution = 1.5 is invalid'),
        ('absorber.type', ['none', 'single'], 'bounds need a numeric parameter'),
        ('absorber.mas_ratio', [0.02, 0.1], "did you mean 'absorber.mass_ratio'"),
    ]
    for name, entry, words in refused:
        with pytest.raises(ConfigError) as caught:
            parse_bounds(name, entry, where)
        assert str(caught.value).startswith(where) and words in str(caught.value), (
            name, entry, str(caught.value))


def test_base_parameters_and_sets(tmp_path: Path) -> None:
    (tmp_path / 'designs').mkdir()
    path = tmp_path / 'designs' / 'd.yaml'
    base, common = parse_base(str(SINGLE), path, 'd.yaml: base: ')
    assert base == SINGLE and common == read_param_file(SINGLE)
    assert parse_base(None, path, 'd.yaml: base: ') == (None, {})
    with pytest.raises(ConfigError, match=r'^d.yaml: base: no parameter file .*nothing.yaml'):
        parse_base('../nothing.yaml', path, 'd.yaml: base: ')
    assert parse_parameters({'absorber': {'restitution': 1}, 'model.rtol': 1e-9},
                            'd.yaml: set: ') == {'absorber.restitution': 1.0,
                                                 'model.rtol': 1e-9}
    with pytest.raises(ConfigError, match=r'^d.yaml: set.absorber.restitution: '):
        parse_parameters({'absorber.restitution': 2}, 'd.yaml: set: ')
    assert parse_sets(None, 'd.yaml: ', ()) == [{}]
    assert parse_sets([{'absorber.type': 'double'}, None], 'd.yaml: ', ()) == [
        {'absorber.type': 'double'}, {}]
    with pytest.raises(ConfigError, match=r'^d.yaml: sets\[0\].absorber.type: .*also in'):
        parse_sets([{'absorber.type': 'double'}], 'd.yaml: ', {'absorber.type'})


def test_keys_and_run_settings() -> None:
    keys = ('base', 'over', 'vary', 'budget')
    assert check_keys({'over': {}, 'budget': 3}, keys, 'd.yaml: ') == {'over': {}, 'budget': 3}
    with pytest.raises(ConfigError, match=r'd.yaml: budjet: unknown key \(did you mean '
                                          r"'budget'\?\); allowed are base, over"):
        check_keys({'budjet': 3}, keys, 'd.yaml: ')
    with pytest.raises(ConfigError, match='d.yaml: expected a mapping with the keys'):
        check_keys([1, 2], keys, 'd.yaml: ')
    assert parse_duration(60, 'd.yaml: duration: ') == 60.0
    with pytest.raises(ConfigError, match=r'^d.yaml: duration: 0 is invalid'):
        parse_duration(0, 'd.yaml: duration: ')
    assert parse_steady_periods(5, 'd.yaml: steady_periods: ') == 5
    with pytest.raises(ConfigError, match=r'^d.yaml: steady_periods: True is invalid'):
        parse_steady_periods(True, 'd.yaml: steady_periods: ')

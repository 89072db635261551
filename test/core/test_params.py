"""Parameters: defaults, files, overrides, and one clear error per invalid value."""

from __future__ import annotations

import math
from pathlib import Path

from pendimpact_ros.core.errors import ConfigError
from pendimpact_ros.core.params import (
    load, NODE_NAME, Params, parse_override, read_param_file, SPEC_BY_NAME, SPECS,
)
import pytest

REPO = Path(__file__).resolve().parents[2]
CONFIGS = sorted((REPO / 'config').glob('*.yaml'))


def test_defaults_are_the_papers_single_stop_case() -> None:
    p = Params()
    assert p['absorber.type'] == 'single'
    assert (p['structure.natural_frequency'], p['structure.damping'],
            p['excitation.amplitude'], p['excitation.frequency']) == (1.5, 0.1, 0.5, 1.5)
    assert (p['absorber.mass_ratio'], p['absorber.restitution'],
            p['absorber.pendulum_frequency']) == (0.04, 0.6, 0.75)
    # l = g / omega^2
    assert p.pendulum_length == pytest.approx(9.81 / 0.75 ** 2)
    assert p.excitation_period == pytest.approx(2 * math.pi / 1.5)


def test_every_spec_default_is_valid_and_described() -> None:
    for spec in SPECS:
        assert spec.check(spec.default) == spec.default or spec.kind == 'float[]'
        assert spec.unit and spec.description
        assert spec.name.count('.') == 1


@pytest.mark.parametrize('path', CONFIGS, ids=lambda p: p.name)
def test_shipped_configs_load(path: Path) -> None:
    p = Params.from_yaml(path)
    # Every file names the node and spells out the physical case it is about.
    assert p.absorber_type in ('none', 'single', 'double', 'classical')
    assert set(read_param_file(path)) <= set(SPEC_BY_NAME)


def test_paper_configs_match_the_papers_figures() -> None:
    single = Params.from_yaml(REPO / 'config' / 'paper_single.yaml')
    double = Params.from_yaml(REPO / 'config' / 'paper_double.yaml')
    classical = Params.from_yaml(REPO / 'config' / 'paper_classical.yaml')
    assert single.to_flat() == Params().to_flat() | {'sim.publish_rate': 100.0}
    assert double['absorber.type'] == 'double' and double['absorber.clearance_angle'] == 0.1
    assert classical['absorber.type'] == 'classical' and classical['absorber.gap'] == 1.0


def test_nested_and_dotted_mappings_are_the_same() -> None:
    nested = Params.from_mapping({'absorber': {'type': 'double', 'clearance_angle': 0.05}})
    dotted = Params.from_mapping({'absorber.type': 'double', 'absorber.clearance_angle': 0.05})
    assert nested == dotted
    assert nested.to_nested()['absorber']['clearance_angle'] == 0.05


def test_yaml_round_trip(tmp_path: Path) -> None:
    p = Params({'absorber.type': 'classical', 'absorber.gap': 0.5,
                'initial.state': [0.1, 0.0, 0.2, 0.0]})
    f = tmp_path / 'p.yaml'
    f.write_text(p.to_yaml())
    assert Params.from_yaml(f) == p


def test_wildcard_node_section_and_merge(tmp_path: Path) -> None:
    f = tmp_path / 'p.yaml'
    f.write_text('/**:\n  ros__parameters:\n    absorber: {restitution: 0.3}\n'
                 f'{NODE_NAME}:\n  ros__parameters:\n    absorber.mass_ratio: 0.1\n')
    p = Params.from_yaml(f)
    assert (p['absorber.restitution'], p['absorber.mass_ratio']) == (0.3, 0.1)


def test_integer_accepted_for_float_but_not_bool() -> None:
    assert Params({'structure.mass': 2})['structure.mass'] == 2.0
    assert isinstance(Params({'structure.mass': 2})['structure.mass'], float)
    with pytest.raises(ConfigError, match='structure.mass'):
        Params({'structure.mass': True})


def test_params_are_frozen() -> None:
    p = Params()
    with pytest.raises(TypeError):
        p.values['absorber.restitution'] = 0.1  # type: ignore[index]
    with pytest.raises(AttributeError):
        p.values = {}  # type: ignore[misc]


def test_overrides() -> None:
    assert parse_override('absorber.restitution=0.8') == ('absorber.restitution', 0.8)
    assert parse_override('initial.state=[0, 0, 0.1, 0]') == ('initial.state', [0, 0, 0.1, 0])
    assert parse_override('absorber.type=double') == ('absorber.type', 'double')
    assert parse_override('model.formulation = paper') == ('model.formulation', 'paper')
    p = load(REPO / 'config' / 'paper_double.yaml', ['absorber.clearance_angle=0.05'])
    assert p['absorber.clearance_angle'] == 0.05
    with pytest.raises(ConfigError, match='NAME=VALUE'):
        parse_override('absorber.restitution')


@pytest.mark.parametrize('typo, suggestion', [
    ('absorber.restitutio', 'absorber.restitution'),
    ('structure.natural_freq', 'structure.natural_frequency'),
    ('absorbr.gap', 'absorber.gap'),
])
def test_unknown_name_suggests_the_nearest(typo: str, suggestion: str) -> None:
    with pytest.raises(ConfigError, match=f"unknown parameter '{typo}'.*{suggestion}"):
        Params.from_mapping({typo: 1.0})
    with pytest.raises(ConfigError, match=suggestion):
        parse_override(f'{typo}=1')


def _bad_values(spec_name: str) -> list[object]:
    spec = SPEC_BY_NAME[spec_name]
    if spec.kind == 'float':
        bad: list[object] = [math.nan, math.inf, 'one', None, True]
        if spec.low is not None:
            bad.append(spec.low if spec.low_open else spec.low - abs(spec.low) - 1.0)
        if spec.high is not None:
            bad.append(spec.high if spec.high_open else spec.high * 2 + 1.0)
        return bad
    if spec.kind == 'int':
        bad = [1.5, 1.0, 'one', None, True]
        if spec.low is not None:
            bad.append(int(spec.low) - 1)
        if spec.high is not None:
            bad.append(int(spec.high) + 1)
        return bad
    if spec.kind == 'bool':
        return [1, 'true', None]
    if spec.kind == 'str':
        return [3, None] + (['not-a-choice'] if spec.choices else [])
    if spec.kind == 'float[]':
        return [[0.0, 0.0, 0.0], [0.0, 0.0, math.nan, 0.0], 'abc', 5.0]
    raise AssertionError(spec.kind)


@pytest.mark.parametrize('name', [s.name for s in SPECS])
def test_each_invalid_value_names_parameter_value_and_allowed(name: str) -> None:
    for value in _bad_values(name):
        with pytest.raises(ConfigError) as info:
            Params({name: value})
        message = str(info.value)
        assert message.startswith(f'{name} = {value!r} is invalid: allowed is '), message
        assert SPEC_BY_NAME[name].allowed() in message


@pytest.mark.parametrize('values, words', [
    ({'absorber.type': 'single', 'initial.state': [0, 0, -0.01, 0]}, '0 <= s <= 2 pi'),
    ({'absorber.type': 'single', 'initial.state': [0, 0, 6.3, 0]}, '0 <= s <= 2 pi'),
    ({'absorber.type': 'double', 'initial.state': [0, 0, 0.2, 0]}, 'clearance_angle = 0.1'),
    ({'absorber.type': 'classical', 'initial.state': [0, 0, -1.5, 0]}, 'absorber.gap = 1'),
    ({'absorber.type': 'none', 'initial.state': [0, 0, 0.1, 0]}, 'no absorber coordinate'),
    ({'absorber.type': 'double', 'absorber.clearance_angle': 1.5,
      'initial.state': [0, 0, 1.58, 0]}, 'clearance_angle'),
    ({'model.formulation': 'paper', 'absorber.mass_ratio': 1.0}, 'singular'),
])
def test_cross_parameter_rules(values: dict[str, object], words: str) -> None:
    with pytest.raises(ConfigError, match=words):
        Params(values)


def test_bad_files(tmp_path: Path) -> None:
    cases = {
        'missing.yaml': None,
        'syntax.yaml': 'pendimpact_sim: [unclosed\n',
        'othernode.yaml': 'other_node:\n  ros__parameters: {}\n',
        'noparams.yaml': 'pendimpact_sim:\n  absorber: {}\n',
        'unknown.yaml': 'pendimpact_sim:\n  ros__parameters:\n    absorber: {stiffness: 1}\n',
        'list.yaml': '- 1\n- 2\n',
    }
    for name, text in cases.items():
        path = tmp_path / name
        if text is not None:
            path.write_text(text)
        with pytest.raises(ConfigError) as info:
            Params.from_yaml(path)
        assert str(path) in str(info.value), info.value
        assert '\n' not in str(info.value)


def test_exponent_floats_are_numbers_as_in_ros(tmp_path: Path) -> None:
    # YAML 1.1 alone reads 1e-4 as a string; ROS 2's parameter parser reads a double.
    assert parse_override('model.euler_step=1e-4') == ('model.euler_step', 1e-4)
    assert parse_override('initial.state=[0, 1E-3, 0, -2e2]')[1] == [0, 1e-3, 0, -200.0]
    f = tmp_path / 'p.yaml'
    f.write_text(f'{NODE_NAME}:\n  ros__parameters:\n    model: {{rtol: 1e-10, '
                 "euler_step: 5e-4}\n    record: {path: '1e-4'}\n")
    p = Params.from_yaml(f)
    assert (p['model.rtol'], p['model.euler_step'], p['record.path']) == (1e-10, 5e-4, '1e-4')


def test_lenient_reading_collects_unknown_names_and_allows_no_section(tmp_path: Path) -> None:
    # How the node reads its own section: a ROS node has parameters of its own, and a
    # file may hold only sections for other nodes.
    f = tmp_path / 'p.yaml'
    f.write_text(f'{NODE_NAME}:\n  ros__parameters:\n    use_sim_time: true\n'
                 '    absorber: {mas_ratio: 0.1, restitution: 0.3}\n'
                 '/**:\n  ros__parameters: {absorber: {gap: 0.5}}\n')
    unknown: list[str] = []
    flat = read_param_file(f, wildcard=False, unknown=unknown)
    assert flat == {'absorber.restitution': 0.3}
    # use_sim_time is rclpy's own (ROS_NODE_PARAMETERS): neither ours nor unknown.
    assert unknown == ['absorber.mas_ratio']
    other = tmp_path / 'other.yaml'
    other.write_text('other_node:\n  ros__parameters: {x: 1}\n')
    assert read_param_file(other, unknown=[]) == {}
    with pytest.raises(ConfigError, match='unknown parameter'):
        read_param_file(f)


def test_a_key_given_twice_is_refused(tmp_path: Path) -> None:
    # PyYAML alone keeps the last of two equal keys, so a value would vanish unsaid.
    f = tmp_path / 'p.yaml'
    f.write_text(f'{NODE_NAME}:\n  ros__parameters:\n    absorber:\n      restitution: 0.3\n'
                 '      restitution: 0.9\n')
    with pytest.raises(ConfigError, match=r"p.yaml: 'restitution' is given twice \(line 5\)"):
        Params.from_yaml(f)

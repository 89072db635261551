"""Parameter files under ROS 2's rules, YAML within limits, and what the messages say."""

from __future__ import annotations

from pathlib import Path
import time

from helpers.files import write
from pendimpact_ros.core import yaml_files
from pendimpact_ros.core.errors import ConfigError
from pendimpact_ros.core.param_files import check_param_files, parameter_files
from pendimpact_ros.core.param_specs import check_declared
from pendimpact_ros.core.params import load, MAX_RUNS, Params, read_param_file, read_yaml_file
from pendimpact_ros.sweep.schema import load_sweep
import pytest

SECTION = 'pendimpact_sim:\n  ros__parameters:\n'


def test_rerun_mode_off_unquoted_is_a_boolean_and_the_message_says_to_quote_it(
        tmp_path: Path) -> None:
    # ROS 2's parser reads a bare off as the boolean false too (test/node/ checks it), so
    # the node refuses it as well: the programs refuse it alike, saying what to write.
    path = write(tmp_path, SECTION + '    rerun: {mode: off}\n', 'p.yaml')
    with pytest.raises(ConfigError) as caught:
        load(path)
    message = str(caught.value)
    assert message.startswith(f'{path}: rerun.mode = False is invalid'), message
    assert "quote the word, e.g. rerun.mode: 'off'" in message
    path.write_text(SECTION + "    rerun: {mode: 'off'}\n", encoding='utf-8')
    assert load(path)['rerun.mode'] == 'off'


def test_y_and_n_are_booleans_as_in_ros(tmp_path: Path) -> None:
    path = write(tmp_path, SECTION + '    sim: {publish_clock: n, start_paused: Y}\n', 'p.yaml')
    params = load(path)
    assert params['sim.publish_clock'] is False and params['sim.start_paused'] is True


def test_an_empty_file_is_refused_and_an_empty_section_is_not(tmp_path: Path) -> None:
    path = write(tmp_path, '# just a comment\n', 'empty.yaml')
    with pytest.raises(ConfigError, match='the parameter file is empty.*give no file'):
        load(path)
    path.write_text(SECTION.rstrip('\n') + ' {}\n', encoding='utf-8')
    assert load(path) == Params()


def test_a_list_of_integers_and_doubles_is_refused_as_ros_refuses_it(tmp_path: Path) -> None:
    path = write(tmp_path, SECTION + '    initial: {state: [0, 0, 0.1, 0]}\n', 'p.yaml')
    with pytest.raises(ConfigError, match=r'mixes integer and double: write every number '
                                          r'with a decimal point, \[0.0, 0.0, 0.1, 0.0\]'):
        load(path)
    path.write_text(SECTION + '    initial: {state: [0, 0, 0, 0]}\n', encoding='utf-8')
    assert load(path)['initial.state'] == (0.0, 0.0, 0.0, 0.0)


def test_rclpys_own_parameters_are_accepted_and_ignored_offline(tmp_path: Path) -> None:
    path = write(tmp_path, '/pendimpact_sim:\n  ros__parameters:\n    use_sim_time: false\n'
                 '    start_type_description_service: true\n'
                 '    absorber: {type: double}\n', 'dump.yaml')
    assert read_param_file(path) == {'absorber.type': 'double'}
    path.write_text(SECTION + '    use_sim_time: 1\n', encoding='utf-8')
    with pytest.raises(ConfigError, match='use_sim_time = 1 is invalid: allowed is true or '
                                          'false'):
        check_param_files(['--ros-args', '--params-file', str(path)])


def test_a_section_in_a_namespace_is_read_when_it_is_the_only_one(tmp_path: Path) -> None:
    # `ros2 param dump` of a rig in namespace /rig1 writes /rig1/pendimpact_sim.
    one = SECTION.replace('pendimpact_sim', '/rig1/pendimpact_sim') + '    absorber: ' \
        '{type: double}\n'
    path = write(tmp_path, one, 'rig1.yaml')
    assert read_param_file(path) == {'absorber.type': 'double'}
    assert read_param_file(path, wildcard=False, unknown=[]) == {}   # as the node reads it
    nested = 'rig1:\n  pendimpact_sim:\n    ros__parameters:\n      absorber: {type: double}\n'
    path.write_text(nested, encoding='utf-8')
    assert read_param_file(path) == {'absorber.type': 'double'}
    path.write_text(one + one.replace('rig1', 'rig2'), encoding='utf-8')
    with pytest.raises(ConfigError, match="several namespaces.*'/rig1/pendimpact_sim', "
                                          "'/rig2/pendimpact_sim'"):
        read_param_file(path)


def test_the_names_a_node_set_may_hold() -> None:
    check_declared(['absorber.restitution', 'use_sim_time'])
    with pytest.raises(ConfigError, match='a parameter name is empty'):
        check_declared([''])
    with pytest.raises(ConfigError, match="did you mean 'absorber.restitution'"):
        check_declared(['absorber.restitutoin'])


def test_the_params_files_of_a_command_line() -> None:
    args = ['sim', '--params-file', 'not-ros.yaml', '--ros-args', '-p', 'a:=1',
            '--params-file', 'a.yaml', '--', '--params-file', 'b.yaml', '--ros-args',
            '--params-file', 'c.yaml']
    assert parameter_files(args) == ['a.yaml', 'c.yaml']
    with pytest.raises(ConfigError, match='--params-file needs the path'):
        parameter_files(['sim', '--ros-args', '--params-file'])


def test_a_quote_is_short_and_cheap_whatever_the_value() -> None:
    shared: list[object] = ['lol'] * 9
    for _ in range(30):          # 9**30 elements, if anything walked it all
        shared = [shared] * 9
    start = time.perf_counter()
    for value in ('x' * 10_000_000, shared, {'k' * 1000: list(range(10 ** 6))}, 1.5):
        assert len(yaml_files.quote(value)) <= yaml_files.QUOTE_CHARS
    assert time.perf_counter() - start < 0.5
    assert yaml_files.quote('off') == "'off'"


def test_an_unknown_name_of_a_megabyte_is_quoted_short(tmp_path: Path) -> None:
    path = write(tmp_path, SECTION + f'    {"n" * 500_000}: 1\n', 'p.yaml')
    with pytest.raises(ConfigError) as caught:
        load(path)
    assert len(str(caught.value)) < len(str(path)) + 150


def test_a_sweep_is_bounded_before_its_ranges_expand(tmp_path: Path) -> None:
    limit = yaml_files.MAX_LIST_LENGTH
    at = write(tmp_path, f'vary:\n  excitation.frequency: {{start: 1, stop: 2, num: {limit}}}\n')
    assert read_yaml_file(at, 'sweep file')['vary']['excitation.frequency']['num'] == limit
    past = write(tmp_path, f'vary:\n  excitation.frequency: {{start: 1, stop: 2, num: '
                 f'{limit + 1}}}\n', 'past.yaml')
    with pytest.raises(ConfigError, match=f'vary.excitation.frequency: num: {limit + 1:,} '
                                          'values are beyond the limit'):
        load_sweep(past)
    # 100 x 1000 runs are the most a sweep may ask for; a list of sets multiplies too.
    product = ('vary:\n  excitation.frequency: {start: 1, stop: 2, num: 1000}\n'
               '  absorber.restitution: {start: 0.1, stop: 0.9, num: 100}\n')
    assert MAX_RUNS == 100_000
    read_yaml_file(write(tmp_path, product, 'product.yaml'), 'sweep file')
    more = write(tmp_path, product + 'sets: [{absorber.type: single}, {absorber.type: double}]\n',
                 'more.yaml')
    with pytest.raises(ConfigError, match='more than 100,000 runs'):
        load_sweep(more)


def test_aliases_within_the_limits_work_in_a_sweep_file(tmp_path: Path) -> None:
    path = write(tmp_path, 'duration: 1\nvary:\n  absorber.restitution: &r [0.5, 0.6]\n'
                 'sets:\n  - {absorber.type: single}\n  - {absorber.type: double, '
                 'initial.state: &zero [0.0, 0.0, 0.0, 0.0]}\n'
                 '  - {absorber.type: classical, initial.state: *zero}\n')
    assert len(load_sweep(path)) == 6

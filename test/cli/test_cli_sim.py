"""The installed ``sim`` program's own arguments: --help, --version, and -p names checked."""

from __future__ import annotations

import os
import random
import subprocess
import time

from helpers.installed import installed, program
from pendimpact_ros.cli.sim import check_parameter_rules, split_arguments
from pendimpact_ros.core.errors import ConfigError
import pytest


def sim(*args: str, timeout: float = 30.0) -> tuple[subprocess.CompletedProcess[str], float]:
    """Run the installed sim on a domain of its own; return it and its wall time [s]."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(random.SystemRandom().randrange(1, 102)),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', CI='1')
    start = time.monotonic()
    done = subprocess.run([str(program('sim')), *args], capture_output=True, text=True,
                          timeout=timeout, check=False, env=env)
    return done, time.monotonic() - start


def test_help_and_version_print_and_exit_without_a_node() -> None:
    version = installed('share', 'pendimpact_ros', 'package.xml').read_text()
    done, _ = sim('--help')
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith('usage: sim') and '--params-file' in done.stdout
    assert 'exit codes:' in done.stdout
    # No node: nothing logged, no simulation started.
    assert done.stderr == ''
    done, _ = sim('--version')
    assert done.returncode == 0 and done.stderr == ''
    name, number = done.stdout.split()
    assert name == 'sim' and f'<version>{number}</version>' in version


def test_a_misspelt_parameter_on_the_command_line_is_refused_with_the_nearest() -> None:
    done, _ = sim('--ros-args', '-p', 'absorber.restitutoin:=0.5')
    assert done.returncode == 2
    assert done.stderr.splitlines() == [
        "sim: error: -p absorber.restitutoin:=0.5: unknown parameter 'absorber.restitutoin';"
        " did you mean 'absorber.restitution'?"]


def test_arguments_outside_ros_args_are_refused() -> None:
    # `sim config/paper_single.yaml` would otherwise start on the defaults, silently.
    done, _ = sim('config/paper_single.yaml')
    assert done.returncode == 2 and len(done.stderr.splitlines()) == 1
    assert 'unrecognized arguments: config/paper_single.yaml' in done.stderr
    assert '--params-file' in done.stderr


def test_the_ros_arguments_are_split_as_rcl_reads_them() -> None:
    own, rules, node = split_arguments([
        '--ros-args', '--params-file', 'a.yaml', '-p', 'x:=1', '-r', '__node:=rig', '--',
        '--help', '--ros-args', '--param', 'y:=2', '--log-level', 'debug'])
    assert own == ['--help'] and rules == ['x:=1', 'y:=2'] and node == 'rig'


@pytest.mark.parametrize('rule', [
    'absorber.restitution:=0.5', 'use_sim_time:=true', 'pendimpact_sim:model.rtol:=1e-9',
    'rig:absorber.gap:=0.1', 'other_node:anything:=1', '/ns/other:anything:=1'])
def test_rules_for_the_node_or_for_others_pass(rule: str) -> None:
    check_parameter_rules([rule], node_name='rig')


@pytest.mark.parametrize('rule, nearest', [
    ('absorber.restitutoin:=0.5', 'absorber.restitution'),
    ('rig:sim.publish_rat:=100.0', 'sim.publish_rate'),
    ('/ns/pendimpact_sim:absorbr.gap:=0.1', 'absorber.gap')])
def test_rules_for_no_parameter_of_the_node_fail(rule: str, nearest: str) -> None:
    with pytest.raises(ConfigError, match=f"did you mean '{nearest}'"):
        check_parameter_rules([rule], node_name='rig')


@pytest.mark.parametrize('rule', [
    'sim.publish_rate:=[1', 'absorber.restitution:={a', "record.path:='", 'record.path:=]',
    'absorber.restitution:=', 'absorber.restitution:={a: 1}', 'absorber.restitution:=a: b',
    'model.rtol:=[1, 2.5]', 'other_node:x:=[true, 1]', 'record.path:=*a', 'record.path:=@x'])
def test_values_rcl_cannot_parse_are_refused_before_it_sees_them(rule: str) -> None:
    # Each of these makes rclpy.init raise (checked by hand with rclpy.init(args=...)).
    with pytest.raises(ConfigError, match='^-p .*:=') as refused:
        check_parameter_rules([rule], node_name='rig')
    assert '\n' not in str(refused.value) and len(str(refused.value)) < 240


@pytest.mark.parametrize('rule', [
    'record.path:=abc', 'model.rtol:=[1.0, 2.5]', 'record.path:="[1].mcap"', 'sim.paused:=~',
    'record.path:=a # b'])
def test_values_rcl_parses_pass(rule: str) -> None:
    name = rule.partition(':=')[0]
    check_parameter_rules([rule.replace(name, 'other:' + name)], node_name='rig')


def test_a_malformed_value_ends_sim_in_one_line_and_exit_2() -> None:
    done, _ = sim('--ros-args', '-p', 'sim.publish_rate:=[1')
    assert done.returncode == 2, done.stderr
    assert done.stderr.splitlines() == [
        "sim: error: -p 'sim.publish_rate:=[1': the value is not valid YAML at column 3 "
        "(expected ',' or ']', but got '<stream end>'); a string with special characters "
        "of YAML goes in quotes, as -p 'record.path:=\"[1].mcap\"'"]

"""
The launch files, as installed: what they declare, what they start, and those processes run.

launch and launch_ros cannot be installed here: PyPI has neither (no ros-jazzy-launch,
no ros-jazzy-launch-ros; the ``launch`` 0.1.3 there is another project), and launch_ros
imports composition_interfaces, which has no wheel either. So LaunchService cannot run
the files. What can run does: the files are read as Python source (they declare the
arguments of pendimpact_ros.node.launch_plan and start what it plans), the plan is run
for the launch arguments, and the processes it plans are started by this test with the
command lines launch_ros gives a Node (``lib/PKG/EXE ARGS --ros-args -r __node:=NAME
-r __ns:=/NS --params-file F ... --log-level L``, a parameter mapping written to a file
as launch_ros does), then observed over DDS. robot_state_publisher and rviz2 are C++
programs with no wheel: their plan is checked, and the URDF command robot_state_publisher
would get is run.
"""

from __future__ import annotations

import ast
import os
from pathlib import Path
import subprocess
import sys
from typing import Any
from xml.etree import ElementTree

from helpers.installed import installed
from helpers.node_process import DOMAIN, Observer
from pendimpact_ros.core.errors import ConfigError
from pendimpact_ros.node import launch_plan
import pytest
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String
import yaml

SHARE = installed('share', 'pendimpact_ros')
LIB = installed('lib', 'pendimpact_ros')
FOLDERS = {'share': str(SHARE), 'lib': str(LIB)}


def _tree(name: str) -> ast.Module:
    path = SHARE / 'launch' / name
    return ast.parse(path.read_text(), filename=str(path))


@pytest.mark.parametrize('name, arguments', [
    ('sim.launch.py', 'SIM_ARGUMENTS'), ('two_rigs.launch.py', 'TWO_RIG_ARGUMENTS')])
def test_each_launch_file_declares_the_plans_arguments_and_starts_its_processes(
        name: str, arguments: str) -> None:
    tree = _tree(name)
    assert 'generate_launch_description' in [
        n.name for n in tree.body if isinstance(n, ast.FunctionDef)]
    attributes = {n.attr for n in ast.walk(tree) if isinstance(n, ast.Attribute)}
    plan = 'sim' if name == 'sim.launch.py' else 'two_rigs'
    assert {arguments, plan, 'declare', 'node_action'} <= attributes
    # What the files import is what package.xml says they need at run time.
    imported = {n.module.split('.')[0] for tree in (tree, _tree('rig_actions.py'))
                for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
    manifest = ElementTree.parse(SHARE / 'package.xml').getroot()
    depends = {e.text for e in manifest.iter('exec_depend')}
    assert imported - {'pendimpact_ros'} <= depends, imported - depends
    assert {'launch', 'launch_ros', 'ament_index_python'} <= imported


def test_the_arguments_a_test_rig_is_expected_to_have() -> None:
    names = {a.name for a in launch_plan.SIM_ARGUMENTS}
    assert {'use_sim_time', 'real_time_factor', 'publish_rate', 'publish_clock',
            'record_path', 'rerun_mode', 'log_level', 'namespace', 'frame_prefix',
            'params_file', 'robot_state_publisher', 'rviz'} <= names
    for argument in (*launch_plan.SIM_ARGUMENTS, *launch_plan.TWO_RIG_ARGUMENTS):
        assert argument.description
        assert not argument.choices or argument.default in argument.choices, argument


def test_one_rig_by_default_on_the_installed_config() -> None:
    (node,) = launch_plan.sim({}, **FOLDERS)
    assert (node.package, node.executable, node.name, node.namespace) == (
        'pendimpact_ros', 'sim', 'pendimpact_sim', '')
    assert node.parameters == (str(SHARE / 'config' / 'paper_single.yaml'),
                               {'tf.frame_prefix': ''})
    assert node.ros_arguments == ('--log-level', 'info')
    assert (LIB / node.executable).is_file()


def test_arguments_set_the_parameters_they_name() -> None:
    (node,) = launch_plan.sim({'namespace': 'rig7', 'real_time_factor': '5',
                               'publish_rate': '250', 'publish_clock': 'false',
                               'record_path': '/tmp/x.mcap', 'rerun_mode': 'save',
                               'tf_rate': '20', 'log_level': 'warn'}, **FOLDERS)
    assert node.namespace == 'rig7' and node.ros_arguments == ('--log-level', 'warn')
    assert node.parameters[-1] == {
        'sim.real_time_factor': 5.0, 'sim.publish_rate': 250.0, 'sim.publish_clock': False,
        'record.path': '/tmp/x.mcap', 'rerun.mode': 'save', 'tf.rate': 20.0,
        'tf.frame_prefix': 'rig7/'}


@pytest.mark.parametrize('args, words', [
    ({'real_time_factor': 'fast'}, 'sim.real_time_factor'),
    ({'real_time_factor': '500'}, 'sim.real_time_factor'),
    ({'rerun_mode': 'show'}, 'rerun_mode'),
    ({'log_level': 'loud'}, 'log_level'),
    ({'robot_state_publisher': 'yes'}, "'true', 'false'"),
    ({'use_sim_time': 'yes'}, 'use_sim_time'),
    ({'frame_prefix': '/rig1/'}, 'tf.frame_prefix')])
def test_a_bad_argument_is_refused_in_one_line(args: dict[str, str], words: str) -> None:
    with pytest.raises(ConfigError, match=words) as info:
        launch_plan.sim(args, **FOLDERS)
    assert '\n' not in str(info.value)


def test_parameter_values_keep_their_types_in_the_files(tmp_path: Path) -> None:
    # What launch_ros would read as YAML (an empty string, off) goes in a file as it is.
    (node,) = launch_plan.sim({'rerun_mode': 'off', 'publish_clock': 'false'}, **FOLDERS)
    *files, written = launch_plan.parameter_files(node, str(tmp_path))
    assert files == [str(SHARE / 'config' / 'paper_single.yaml')]
    section = yaml.safe_load(Path(written).read_text())['/**']['ros__parameters']
    assert section == {'rerun.mode': 'off', 'sim.publish_clock': False, 'tf.frame_prefix': ''}


def test_robot_state_publisher_takes_over_tf_with_the_same_prefix() -> None:
    node, rsp = launch_plan.sim({'namespace': 'rig1', 'robot_state_publisher': 'true',
                                 'use_sim_time': 'true'}, **FOLDERS)
    assert node.parameters[-1]['tf.rate'] == 0.0                 # one source per frame
    assert (rsp.package, rsp.executable, rsp.namespace) == (
        'robot_state_publisher', 'robot_state_publisher', 'rig1')
    assert rsp.parameters == ({'frame_prefix': 'rig1/', 'use_sim_time': True},)
    assert node.parameters[-1]['tf.frame_prefix'] == 'rig1/'
    # Its robot_description: the urdf program's output on the node's files, which is the
    # URDF the node publishes (test_cli_urdf.py), with the bare link names it expects.
    assert rsp.urdf_command is not None
    text = launch_plan.command_text(rsp.urdf_command)
    done = subprocess.run(text, shell=True, capture_output=True, text=True, timeout=60,
                          check=True)
    links = {link.get('name') for link in ElementTree.fromstring(done.stdout).iter('link')}
    assert links == {'world', 'main_mass', 'pendulum', 'bob'}


def test_rviz_opens_the_shipped_config_or_the_rigs_copy(tmp_path: Path) -> None:
    *_, rviz = launch_plan.sim({'rviz': 'true'}, **FOLDERS)
    assert rviz.executable == 'rviz2'
    assert rviz.arguments == ('-d', str(SHARE / 'config' / 'rviz' / 'pendimpact.rviz'))
    shipped = yaml.safe_load(Path(rviz.arguments[1]).read_text())
    assert shipped['Visualization Manager']['Global Options']['Fixed Frame'] == 'world'
    *_, rviz = launch_plan.sim({'rviz': 'true', 'namespace': 'rig2'}, **FOLDERS,
                               workdir=str(tmp_path))
    config = yaml.safe_load(Path(rviz.arguments[1]).read_text())
    manager = config['Visualization Manager']
    assert manager['Global Options']['Fixed Frame'] == 'rig2/world'
    (model,) = [d for d in manager['Displays']
                if d['Class'] == 'rviz_default_plugins/RobotModel']
    assert model['TF Prefix'] == 'rig2'
    assert model['Description Topic']['Value'] == '/rig2/robot_description'
    assert model['Description Topic']['Durability Policy'] == 'Transient Local'


def command_line(process: launch_plan.Process, folder: Path) -> list[str]:
    """Return the command line launch_ros starts a Node with (its parameters as files)."""
    line = [str(LIB / process.executable), *process.arguments, '--ros-args',
            '-r', f'__node:={process.name}']
    if process.namespace:
        line += ['-r', f'__ns:=/{process.namespace.strip("/")}']
    # The files launch/rig_actions.py hands to launch_ros, which passes each so.
    for path in launch_plan.parameter_files(process, str(folder)):
        line += ['--params-file', path]
    return [*line, *process.ros_arguments]


def test_the_two_rigs_run_side_by_side(tmp_path: Path) -> None:
    processes = launch_plan.two_rigs({'real_time_factor': '2', 'log_level': 'warn',
                                      'record_dir': str(tmp_path)}, **FOLDERS)
    assert [(p.executable, p.namespace) for p in processes] == [
        ('sim', 'rig1'), ('sim', 'rig2')]
    env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    logs = [tmp_path / f'{p.namespace}.log' for p in processes]
    started = []
    observer = Observer('')
    try:
        for process, log in zip(processes, logs):
            with open(log, 'wb') as out:
                started.append(subprocess.Popen(command_line(process, tmp_path), stdout=out,
                                                stderr=subprocess.STDOUT, env=env))
        states = {ns: observer.record(JointState, f'/{ns}/joint_states') for ns in
                  ('rig1', 'rig2')}
        urdf = {ns: observer.record(String, f'/{ns}/robot_description', latched=True)
                for ns in ('rig1', 'rig2')}
        clock = observer.record(Clock, '/clock')
        observer.spin_until(lambda: all(len(s) > 20 for s in states.values())
                            and all(urdf.values()) and bool(clock), timeout=60.0)
        # Two rigs, two mechanisms (the double stop on rig2), one /clock: rig1's.
        assert 'pendulum_joint' in states['rig2'][-1][1].name
        assert urdf['rig1'][0][1].data != urdf['rig2'][0][1].data
        # (Each node has a /clock publisher; rig2's says nothing.)
        for ns, publishes in (('rig1', True), ('rig2', False)):
            value = _get(observer, f'/{ns}/pendimpact_sim', 'sim.publish_clock')
            assert value.bool_value is publishes
        for ns in ('rig1', 'rig2'):
            value = _get(observer, f'/{ns}/pendimpact_sim', 'sim.real_time_factor')
            assert value.double_value == 2.0
            assert _get(observer, f'/{ns}/pendimpact_sim',
                        'tf.frame_prefix').string_value == f'{ns}/'
    finally:
        observer.close()
        for child in started:
            child.terminate()
        for child in started:
            child.wait(30)
    for child, log in zip(started, logs):
        assert child.returncode == 0, log.read_text()
    # Each rig recorded to its own file in record_dir.
    assert sorted(p.name for p in tmp_path.glob('*.mcap')) == ['rig1.mcap', 'rig2.mcap']


def _get(observer: Observer, node: str, name: str) -> Any:
    from rcl_interfaces.srv import GetParameters

    (value,) = observer.call(GetParameters, f'{node}/get_parameters',
                             GetParameters.Request(names=[name]), timeout=30.0).values
    return value


def test_launch_cannot_be_installed_here() -> None:
    # If this fails, launch has become installable: run the launch files with
    # LaunchService in these tests instead of by hand.
    found = subprocess.run([sys.executable, '-c', 'import launch_ros'], capture_output=True,
                           timeout=60, check=False)
    assert found.returncode != 0


def test_the_ros2_control_launch_starts_the_rig_and_the_controllers_it_ships() -> None:
    path = installed('share', 'pendimpact_ros', 'launch', 'ros2_control.launch.py')
    assert path.is_file(), f'{path} is missing: colcon did not install it'
    tree = ast.parse(path.read_text(), filename=str(path))
    nodes = [{k.arg: k.value for k in n.keywords} for n in ast.walk(tree)
             if isinstance(n, ast.Call) and getattr(n.func, 'id', None) == 'Node']
    started = {(ast.literal_eval(n['package']), ast.literal_eval(n['executable'])): n
               for n in nodes}
    assert set(started) == {('pendimpact_ros', 'sim'),
                            ('controller_manager', 'ros2_control_node'),
                            ('controller_manager', 'spawner')}
    # The controllers file is installed, and the spawner starts what it declares.
    controllers = installed('share', 'pendimpact_ros', 'config', 'ros2_control',
                            'controllers.yaml')
    strings = {n.value for n in ast.walk(tree) if isinstance(n, ast.Constant)}
    assert {'ros2_control', 'controllers.yaml'} <= strings
    declared = yaml.safe_load(controllers.read_text())
    manager = declared['controller_manager']['ros__parameters']
    kinds = {name: entry['type'] for name, entry in manager.items() if isinstance(entry, dict)}
    assert kinds == {'joint_state_broadcaster': 'joint_state_broadcaster/JointStateBroadcaster',
                     'effort_controller': 'effort_controllers/JointGroupEffortController'}
    spawned = ast.literal_eval(started[('controller_manager', 'spawner')]['arguments'])
    assert spawned == list(kinds)
    # The effort controller commands the URDF block's one effort joint.
    assert declared['effort_controller']['ros__parameters']['joints'] == ['main_mass_joint']
    assert manager['use_sim_time'] is True

"""
launch/sim.launch.py, as installed: what it starts.

launch and launch_ros are not installable here (docs/node.md), so the launch file
cannot be run by the tests; it is read as Python source instead, and what it starts is
checked against the installed program and parameter file. On a ROS 2 installation
``ros2 launch pendimpact_ros sim.launch.py`` runs it.
"""

from __future__ import annotations

import ast
import os

from helpers.installed import installed
import yaml


def test_the_launch_file_starts_the_installed_sim_on_the_installed_config() -> None:
    path = installed('share', 'pendimpact_ros', 'launch', 'sim.launch.py')
    assert path.is_file(), f'{path} is missing: colcon did not install it'
    tree = ast.parse(path.read_text(), filename=str(path))
    functions = [n.name for n in tree.body if isinstance(n, ast.FunctionDef)]
    assert 'generate_launch_description' in functions
    (node,) = [n for n in ast.walk(tree) if isinstance(n, ast.Call)
               and getattr(n.func, 'id', None) == 'Node']
    keywords = {k.arg: k.value for k in node.keywords}
    constants = {k: v.value for k, v in keywords.items() if isinstance(v, ast.Constant)}
    assert constants['package'] == 'pendimpact_ros'
    assert constants['name'] == 'pendimpact_sim'
    program = installed('lib', 'pendimpact_ros', constants['executable'])
    assert program.is_file() and os.access(program, os.X_OK), program
    # The default parameter file is one the package installs.
    strings = {n.value for n in ast.walk(tree) if isinstance(n, ast.Constant)}
    assert 'paper_single.yaml' in strings
    assert installed('share', 'pendimpact_ros', 'config', 'paper_single.yaml').is_file()
    arguments = {n.args[0].value for n in ast.walk(tree) if isinstance(n, ast.Call)
                 and getattr(n.func, 'id', None) == 'DeclareLaunchArgument'}
    assert arguments == {'params_file', 'namespace'}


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

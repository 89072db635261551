"""
Parameter files between ROS and the programs without it: read alike, dumped and loaded.

ROS 2's own parser (rclpy.init with ``--params-file``, in a private context) is the
oracle for what a file means; a dump of the running node, made as ``ros2 param dump``
makes it (its services, its layout), must load offline as it is.
"""

from __future__ import annotations

import os
from pathlib import Path
import random
import subprocess
from typing import Any, Iterator

from helpers.installed import installed, program
from helpers.spinning import spin_until
from pendimpact_ros.core.param_files import read_sections
from pendimpact_ros.core.param_specs import SPECS
from pendimpact_ros.core.params import load
from pendimpact_ros.node.sim_node import SimNode
import pytest
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, ListParameters, SetParameters
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
import yaml

DOMAIN = random.SystemRandom().randrange(1, 102)
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')


def ros_values(path: Path) -> dict[str, Any]:
    """Return the parameters ROS 2's parser gives node /pendimpact_sim from a file."""
    context = Context()
    rclpy.init(args=['x', '--ros-args', '--params-file', str(path)], context=context)
    try:
        node = Node('pendimpact_sim', context=context, allow_undeclared_parameters=True,
                    automatically_declare_parameters_from_overrides=True)
        values = {name: node.get_parameter(name).value for name in node._parameters
                  if name != 'use_sim_time' and name != 'start_type_description_service'}
        node.destroy_node()
        return {k: list(v) if isinstance(v, (list, tuple)) or hasattr(v, 'tolist') else v
                for k, v in values.items()}
    finally:
        rclpy.shutdown(context=context)


def test_ros_and_the_programs_read_the_same_values(tmp_path: Path) -> None:
    # Where YAML 1.1 (PyYAML) and ROS 2 differ, the programs read as ROS does.
    path = tmp_path / 'tricky.yaml'
    path.write_text(
        'pendimpact_sim:\n  ros__parameters:\n'
        '    flags: {a: y, b: n, c: Yes, d: off, e: ON, f: true, g: False}\n'
        "    words: {a: 'off', b: \"y\", c: single, d: '1e-4', e: ''}\n"
        '    numbers: {a: 1e-4, b: 1E3, c: .5, d: -.inf, e: 2, f: +3, g: 0x10, h: 1.}\n'
        '    lists: {a: [1.0, 2.5], b: [1, 2], c: [a, b], d: [true, n]}\n'
        '/**:\n  ros__parameters:\n    other: 1\n', encoding='utf-8')
    ours: dict[str, Any] = {}
    for _, section in read_sections(path):
        ours.update(_flat(section))
    theirs = ros_values(path)
    assert theirs.keys() == ours.keys()
    for name, value in theirs.items():
        mine = ours[name]
        assert type(mine) is type(value) and mine == value, (name, mine, value)


def _flat(mapping: Any, prefix: str = '') -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for key, value in mapping.items():
        if isinstance(value, dict):
            flat.update(_flat(value, f'{prefix}{key}.'))
        else:
            flat[f'{prefix}{key}'] = value
    return flat


class Client:
    """A node that calls another node's parameter services, as the ros2 CLI does."""

    def __init__(self, context: Context, target: Node) -> None:
        self.node = Node('client', context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.executor.add_node(target)
        self.target = target.get_fully_qualified_name()

    def call(self, srv_type: Any, service: str, request: Any) -> Any:
        client = self.node.create_client(srv_type, f'{self.target}/{service}')
        spin_until(self.executor, client.service_is_ready, 20.0)
        future = client.call_async(request)
        spin_until(self.executor, future.done, 20.0)
        self.node.destroy_client(client)
        return future.result()

    def dump(self) -> str:
        """Return the node's parameters as ``ros2 param dump`` prints them (Jazzy)."""
        names = sorted(self.call(ListParameters, 'list_parameters',
                                 ListParameters.Request()).result.names)
        values = self.call(GetParameters, 'get_parameters',
                           GetParameters.Request(names=names)).values
        parameters: dict[str, Any] = {}
        for name, value in zip(names, values):
            node = parameters
            *sections, leaf = name.split('.')
            for section in sections:
                node = node.setdefault(section, {})
            node[leaf] = python(value)
        return str(yaml.dump({self.target: {'ros__parameters': parameters}},
                             default_flow_style=False))


def python(value: ParameterValue) -> Any:
    """Return a parameter value as ros2param's get_value does."""
    fields = {ParameterType.PARAMETER_BOOL: 'bool_value',
              ParameterType.PARAMETER_INTEGER: 'integer_value',
              ParameterType.PARAMETER_DOUBLE: 'double_value',
              ParameterType.PARAMETER_STRING: 'string_value',
              ParameterType.PARAMETER_DOUBLE_ARRAY: 'double_array_value'}
    got = getattr(value, fields[value.type])
    return list(got) if value.type == ParameterType.PARAMETER_DOUBLE_ARRAY else got


@pytest.fixture
def running() -> Iterator[tuple[SimNode, Client]]:
    """Yield a SimNode in namespace /rig1 on paper_double.yaml, and a client of it."""
    context = Context()
    rclpy.init(context=context, domain_id=DOMAIN)
    config = installed('share', 'pendimpact_ros', 'config', 'paper_double.yaml')
    node = SimNode(context=context, namespace='rig1',
                   cli_args=['--ros-args', '--params-file', str(config),
                             '-p', 'sim.real_time_factor:=0.0'])
    client = Client(context, node)
    try:
        yield node, client
    finally:
        client.executor.shutdown()
        node.close()
        node.destroy_node()
        client.node.destroy_node()
        rclpy.try_shutdown(context=context)


def test_a_dump_of_the_running_node_loads_offline_as_is(
        running: tuple[SimNode, Client], tmp_path: Path) -> None:
    node, client = running
    request = SetParameters.Request(parameters=[ParameterMsg(
        name='structure.damping', value=ParameterValue(
            type=ParameterType.PARAMETER_DOUBLE, double_value=0.125))])
    assert client.call(SetParameters, 'set_parameters', request).results[0].successful
    text = client.dump()
    # What makes the dump more than our own names: rclpy's parameters, the namespace.
    assert text.startswith('/rig1/pendimpact_sim:') and 'use_sim_time' in text
    path = tmp_path / 'dump.yaml'
    path.write_text(text, encoding='utf-8')
    loaded = load(path)
    for spec in SPECS:
        value = node.get_parameter(spec.name).value
        assert loaded[spec.name] == (tuple(value) if spec.kind == 'float[]' else value), spec
    assert loaded['structure.damping'] == 0.125 and loaded['absorber.type'] == 'double'
    # Long enough for the default steady window (20 periods of 2 pi / 1.5 s): no note.
    result = subprocess.run([str(program('simulate')), str(path), '--duration', '90'],
                            capture_output=True, text=True, timeout=120, check=False)
    assert result.returncode == 0 and not result.stderr, result.stderr


def test_a_parameter_named_empty_is_refused_and_not_declared(
        running: tuple[SimNode, Client]) -> None:
    # rclpy's own check lets a set of an undeclared '' through (it tests names for truth).
    node, client = running
    request = SetParameters.Request(parameters=[ParameterMsg(
        name='', value=ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=1))])
    (result,) = client.call(SetParameters, 'set_parameters', request).results
    assert not result.successful and 'name is empty' in result.reason
    assert not node.has_parameter('')
    assert node.set_parameters([Parameter('', Parameter.Type.INTEGER, 1)])[0].successful is False
    assert not node.has_parameter('')

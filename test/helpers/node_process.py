"""The installed ``sim`` as a process, and a test node that observes it over DDS."""

from __future__ import annotations

import os
from pathlib import Path
import random
import subprocess
import time
from typing import Any, Callable

from helpers.installed import installed
from helpers.spinning import spin_for, spin_until
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

# A domain of this test process's own, so that parallel test runs do not hear each other.
DOMAIN = random.SystemRandom().randrange(1, 102)
NODE = 'pendimpact_sim'


def start_sim(log: Path, namespace: str, *ros_args: str,
              domain: int = DOMAIN) -> subprocess.Popen[bytes]:
    """Start the installed ``sim`` on the installed paper_single.yaml."""
    program = installed('lib', 'pendimpact_ros', 'sim')
    config = installed('share', 'pendimpact_ros', 'config', 'paper_single.yaml')
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    with open(log, 'wb') as out:
        return subprocess.Popen(
            [str(program), '--ros-args', '--params-file', str(config),
             '-r', f'__ns:={namespace}', *ros_args],
            stdout=out, stderr=subprocess.STDOUT, env=env)


def stamp_ns(stamp: Any) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


class Observer:
    """A test node in a private context that records topics and calls services."""

    def __init__(self, namespace: str, domain: int = DOMAIN) -> None:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = Node('observer', namespace=namespace, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def record(self, msg_type: Any, topic: str, depth: int = 1000,
               latched: bool = False) -> list[tuple[int, Any]]:
        """Subscribe (reliable) and return the list that fills with (receipt ns, msg)."""
        received: list[tuple[int, Any]] = []
        profile = QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL if latched
                             else DurabilityPolicy.VOLATILE)
        self.node.create_subscription(
            msg_type, topic, lambda m: received.append((time.monotonic_ns(), m)), profile)
        return received

    def spin_until(self, done: Callable[[], bool], timeout: float = 10.0) -> None:
        spin_until(self.executor, done, timeout)

    def spin_for(self, seconds: float) -> None:
        spin_for(self.executor, seconds)

    def call(self, srv_type: Any, name: str, request: Any, timeout: float = 10.0) -> Any:
        client = self.node.create_client(srv_type, name)
        try:
            self.spin_until(client.service_is_ready, timeout)
            future = client.call_async(request)
            self.spin_until(future.done, timeout)
            return future.result()
        finally:
            self.node.destroy_client(client)

    def set_parameter(self, name: str, value: ParameterValue) -> Any:
        request = SetParameters.Request(parameters=[ParameterMsg(name=name, value=value)])
        (result,) = self.call(SetParameters, f'{NODE}/set_parameters', request).results
        return result

    def get_parameter(self, name: str) -> ParameterValue:
        request = GetParameters.Request(names=[name])
        (value,) = self.call(GetParameters, f'{NODE}/get_parameters', request).values
        return value

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def double(value: float) -> ParameterValue:
    return ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)

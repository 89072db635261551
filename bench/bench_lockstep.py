"""
Lockstep's speed: steps a second a trivial controller reaches against the rig, against DDS.

One run, two peers, each a process of its own observed from this one (the controller):

1. the installed ``sim`` with ``sim.lockstep:=true``: each ``joint_commands`` message
   advances one publish period and the node publishes the state (joint_states,
   main_mass/accel, /clock) at its end;
2. an echo node (this file with ``--echo``, rclpy like the rig): each ``joint_commands``
   message is answered at once with a ``joint_states`` message, same types, same QoS.

The controller is the same against both: it answers each joint state with one command
(effort 0, in ros2_control's layout), so the measure is the round trip. It reports steps
per second over ``--duration`` s after a warm-up, the round trip (its inverse) and the
ratio rig / echo: what the rig costs on top of DDS and rclpy. Against the rig it checks that
each state received is exactly one period after the one before (one chain of steps).

    source install/setup.bash && .venv/bin/python bench/bench_lockstep.py [--duration S]

The machine's load average is printed with the figures: on a shared machine they say as
much about the neighbours as about the rig.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
import random
import signal
import subprocess
import sys
import tempfile
import time
from typing import Any, Sequence

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

REPO = Path(__file__).resolve().parent.parent
DOMAIN = random.SystemRandom().randrange(1, 102)
NODE = 'pendimpact_sim'
RATE = 100.0
PERIOD_NS = 10_000_000
#: The rig's QoS: commands reliable, depth 1000 (core/topics.py); states reliable, depth 10.
COMMANDS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
STATES = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)


def environment() -> dict[str, str]:
    return dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')


def start_rig(namespace: str, log: Any) -> subprocess.Popen[bytes]:
    install = Path(os.environ.get('PENDIMPACT_INSTALL', REPO / 'install'))
    program = install / 'lib' / 'pendimpact_ros' / 'sim'
    if not program.is_file():
        sys.exit(f'bench: {program} is missing: run tools/bootstrap setup first')
    config = REPO / 'config' / 'paper_single.yaml'
    args = [str(program), '--ros-args', '--params-file', str(config),
            '-r', f'__ns:={namespace}', '-p', 'sim.lockstep:=true',
            '-p', f'sim.publish_rate:={RATE}', '-p', 'sim.lockstep_timeout:=0.0']
    return subprocess.Popen(args, stdout=log, stderr=subprocess.STDOUT, env=environment())


def start_echo(namespace: str, log: Any) -> subprocess.Popen[bytes]:
    return subprocess.Popen([sys.executable, __file__, '--echo', namespace], stdout=log,
                            stderr=subprocess.STDOUT, env=environment())


def echo(namespace: str) -> None:
    """Answer each joint command with a joint state, as the rig does (the peer)."""
    rclpy.init()
    node = Node('echo', namespace=namespace)
    state = JointState(name=['main_mass_joint', 'pendulum_joint'], position=[0.0, 0.0],
                       velocity=[0.0, 0.0], effort=[0.0, 0.0])
    publisher = node.create_publisher(JointState, 'joint_states', STATES)
    k = 0

    def on_command(msg: JointState) -> None:
        nonlocal k
        k += 1
        state.header.stamp.sec, state.header.stamp.nanosec = divmod(k * PERIOD_NS, 10**9)
        publisher.publish(state)

    node.create_subscription(JointState, 'joint_commands', on_command, COMMANDS)
    try:
        rclpy.spin(node)
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


class Controller:
    """The trivial controller: one command (effort 0) for each joint state received."""

    def __init__(self, namespace: str) -> None:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=DOMAIN)
        self.node = Node('controller', namespace=namespace, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.command = JointState(name=['main_mass_joint'], effort=[0.0])
        self.publisher = self.node.create_publisher(JointState, 'joint_commands', COMMANDS)
        self.subscription = self.node.create_subscription(JointState, 'joint_states',
                                                          self._on_state, STATES)
        self.received = 0
        self.last_stamp = -1
        self.gaps = 0           # states not one period after the one before

    def _on_state(self, msg: JointState) -> None:
        stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        if self.last_stamp >= 0 and stamp - self.last_stamp != PERIOD_NS:
            self.gaps += 1
        self.last_stamp = stamp
        self.received += 1
        self.publisher.publish(self.command)

    def spin_until(self, done: Any, timeout: float) -> None:
        end = time.monotonic() + timeout
        while not done():
            if time.monotonic() > end:
                raise SystemExit('bench: timed out waiting for the peer')
            self.executor.spin_once(timeout_sec=0.01)

    def run(self, warmup: float, duration: float) -> tuple[float, int]:
        """Return steps per second over ``duration`` s after ``warmup`` s, and the gaps."""
        self.spin_until(lambda: self.publisher.get_subscription_count() > 0
                        and self.subscription.get_publisher_count() > 0, 60.0)
        # One chain of steps: kick it off unless the peer's first state came already.
        self.executor.spin_once(timeout_sec=0.5)
        if not self.received:
            self.publisher.publish(self.command)
        self._spin_for(warmup)
        count, gaps, start = self.received, self.gaps, time.perf_counter()
        self._spin_for(duration)
        elapsed = time.perf_counter() - start
        return (self.received - count) / elapsed, self.gaps - gaps

    def _spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def measure(peer: str, warmup: float, duration: float, logs: Path) -> tuple[float, int]:
    namespace = f'/bench_lockstep_{peer}_{os.getpid()}'
    with open(logs / f'{peer}.log', 'wb') as log:
        process = (start_rig if peer == 'rig' else start_echo)(namespace, log)
        controller = Controller(namespace)
        try:
            return controller.run(warmup, duration)
        finally:
            controller.close()
            process.send_signal(signal.SIGINT)
            try:
                process.wait(timeout=30)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('--duration', type=float, default=10.0,
                        help='seconds measured against each peer (default 10)')
    parser.add_argument('--warmup', type=float, default=2.0,
                        help='seconds before measuring (default 2)')
    parser.add_argument('--echo', metavar='NAMESPACE', help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.echo:
        echo(args.echo)
        return 0
    print(f'load average before: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores')
    with tempfile.TemporaryDirectory() as logs:
        echo_rate, _ = measure('echo', args.warmup, args.duration, Path(logs))
        print(f'echo node: {echo_rate:8.0f} steps/s, round trip {1e6 / echo_rate:7.1f} us '
              f'(load average now {os.getloadavg()[0]:.2f})')
        rig_rate, gaps = measure('rig', args.warmup, args.duration, Path(logs))
        print(f'rig:       {rig_rate:8.0f} steps/s, round trip {1e6 / rig_rate:7.1f} us, '
              f'{gaps} states off the one-period chain '
              f'(load average now {os.getloadavg()[0]:.2f})')
    print(f'ratio rig / echo: {rig_rate / echo_rate:.3f} of the steps a second '
          f'(the rig adds {1e6 / rig_rate - 1e6 / echo_rate:.1f} us a step)')
    print(f'load average after: {os.getloadavg()[0]:.2f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())

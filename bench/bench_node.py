"""
Speed of the sim node as a process: real time at 1000 Hz, and free-run at 100 Hz.

Runs the installed ``sim`` (from ``$PENDIMPACT_INSTALL`` or ./install) in a domain and
namespace of its own and observes it from this process over DDS:

1. Real-time factor 1, 1000 Hz publication, for ``--duration`` s (30) after a warm-up:
   * the share of ticks on time, from the node's own counters (a tick is late when a
     timer slot passes without it, or when it runs out of budget with samples due);
   * the same seen from outside: the lateness of each joint_states message, its DDS
     source timestamp minus the wall time its sample was due (the earliest message
     sets the zero), and the share published within one sample period;
   * publish-to-receive latency to this process: the subscriber callback's wall time
     minus the DDS source timestamp (written when the node publishes), p50 and p99;
     and the DDS part of it alone (reception timestamp minus source timestamp), which
     leaves out the wait for this process's executor.
2. Real-time factor 0 (free-run), 100 Hz publication, no subscriber to the state:
   the real-time factor reached, from /clock over ``--free-run`` s (10).

    source install/setup.bash && .venv/bin/python bench/bench_node.py [--duration S]
        [--fifo PRIORITY]

Targets (issue 3): ticks on time >= 99.9 %, latency p99 <= 1 ms, free-run >= 200.
The machine's load average is printed with the figures: on a shared machine the
timing figures say as much about the neighbours as about the node.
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

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

REPO = Path(__file__).resolve().parent.parent
DOMAIN = random.SystemRandom().randrange(1, 102)
NAMESPACE = f'/bench_node_{os.getpid()}'
NODE = 'pendimpact_sim'


def program(name: str = 'sim') -> Path:
    """Return the installed program ``name``."""
    install = Path(os.environ.get('PENDIMPACT_INSTALL', REPO / 'install'))
    path = install / 'lib' / 'pendimpact_ros' / name
    if not path.is_file():
        sys.exit(f'bench: {path} is missing: run tools/bootstrap setup first')
    return path


def start(log: Any, *parameters: str, priority: int = 0) -> subprocess.Popen[bytes]:
    config = REPO / 'config' / 'paper_single.yaml'
    args = [str(program()), '--ros-args', '--params-file', str(config),
            '-r', f'__ns:={NAMESPACE}']
    if priority:
        # SCHED_FIFO for the node alone (needs CAP_SYS_NICE): what it does when the
        # scheduler lets it run on time, whatever else the machine is doing.
        args = ['chrt', '--fifo', str(priority), *args]
    for parameter in parameters:
        args += ['-p', parameter]
    # CI keeps Rerun's analytics off when the view is on.
    env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               CI='1')
    return subprocess.Popen(args, stdout=log, stderr=subprocess.STDOUT, env=env)


class Observer:
    """This process's node: records joint_states (with DDS timestamps), /clock, diagnostics."""

    def __init__(self, state: bool) -> None:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=DOMAIN)
        self.node = Node('bench', namespace=NAMESPACE, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        # stamp, DDS source and reception timestamps, callback wall time [ns]
        self.samples: list[tuple[int, int, int, int]] = []
        self.clock: list[tuple[int, int]] = []           # wall, sim [ns]
        self.counters: list[tuple[int, dict[str, str]]] = []
        profile = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        if state:
            self.node.create_subscription(JointState, 'joint_states', self._on_state, profile)
        self.node.create_subscription(Clock, '/clock', self._on_clock, profile)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, 10)

    def _on_state(self, msg: JointState, info: dict[str, Any]) -> None:
        now = time.time_ns()
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        self.samples.append((stamp, info['source_timestamp'], info['received_timestamp'],
                             now))

    def _on_clock(self, msg: Clock) -> None:
        self.clock.append((time.monotonic_ns(),
                           msg.clock.sec * 1_000_000_000 + msg.clock.nanosec))

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.hardware_id == f'{NAMESPACE}/{NODE}':
                values = {v.key: v.value for v in status.values}
                self.counters.append((time.monotonic_ns(), values))

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.05)

    def spin_until(self, done: Any, timeout: float) -> None:
        end = time.monotonic() + timeout
        while not done():
            if time.monotonic() > end:
                sys.exit('bench_node: the node did not start (see its log)')
            self.executor.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def stop(process: subprocess.Popen[bytes], timeout: float = 20.0) -> None:
    """Stop the node with SIGINT (kill it after ``timeout`` s)."""
    process.send_signal(signal.SIGINT)
    try:
        process.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()


def real_time(duration: float, rate: float, log: Any, priority: int = 0, *,
              extra: Sequence[str] = (), state: bool = True,
              stop_timeout: float = 20.0) -> dict[str, float]:
    """
    Run the node in real time and return its timing figures.

    ``extra`` are more ``-p`` parameters; with ``state`` False this process does not
    subscribe to the state, and only the node's own counters are reported.
    """
    if priority:
        # The subscriber too, so that the latency is the pipeline's, not this process's
        # wait for a core.
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    observer = Observer(state=state)
    process = start(log, f'sim.publish_rate:={rate}', 'sim.real_time_factor:=1.0', *extra,
                    priority=priority)
    try:
        observer.spin_until(lambda: len(observer.counters) >= 2, timeout=120.0)
        observer.spin_for(2.0)                       # warm-up, discovery
        first_diag = observer.counters[-1][1]
        begin = len(observer.samples)
        observer.spin_for(duration)
        end = len(observer.samples)
        observer.spin_for(1.2)                       # one more diagnostics message
        last_diag = observer.counters[-1][1]
    finally:
        stop(process, stop_timeout)
        observer.close()
        if priority:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))

    def delta(key: str) -> int:
        return int(last_diag[key]) - int(first_diag[key])

    ticks, overruns, backlog = delta('ticks'), delta('overruns'), delta('backlog_ticks')
    counters = {
        'node ticks': float(ticks),
        'node overruns': float(overruns),
        'node backlog ticks': float(backlog),
        'ticks on time [%]': 100.0 * (1.0 - (overruns + backlog) / max(ticks + overruns, 1)),
        'measured real-time factor': float(last_diag['real_time_factor_measured']),
        'sim time at the end [s]': float(last_diag['sim_time']),
    }
    if not state:
        return counters
    samples = np.array(observer.samples[begin:end], dtype=np.int64)
    stamp, source, received, callback = (samples[:, i] for i in range(4))
    period = 1e9 / rate
    lateness = (source - stamp) - np.min(source - stamp)
    latency = callback - source
    dds = received - source
    gaps = int(np.sum(np.diff(stamp) != round(period)))
    return {
        'messages': float(len(samples)),
        'expected': duration * rate,
        'missing in sequence': float(gaps),
        **counters,
        'published within 1 period [%]': 100.0 * float(np.mean(lateness <= period)),
        'lateness p50 [ms]': float(np.percentile(lateness, 50)) / 1e6,
        'lateness p99 [ms]': float(np.percentile(lateness, 99)) / 1e6,
        'lateness max [ms]': float(np.max(lateness)) / 1e6,
        'latency p50 [ms]': float(np.percentile(latency, 50)) / 1e6,
        'latency p99 [ms]': float(np.percentile(latency, 99)) / 1e6,
        'latency max [ms]': float(np.max(latency)) / 1e6,
        'DDS latency p50 [ms]': float(np.percentile(dds, 50)) / 1e6,
        'DDS latency p99 [ms]': float(np.percentile(dds, 99)) / 1e6,
    }


def free_run(duration: float, rate: float, log: Any, *, extra: Sequence[str] = (),
             stop_timeout: float = 20.0) -> dict[str, float]:
    """Run the node as fast as it goes and return its real-time factor."""
    observer = Observer(state=False)
    process = start(log, f'sim.publish_rate:={rate}', 'sim.real_time_factor:=0.0', *extra)
    try:
        observer.spin_until(lambda: len(observer.clock) > 10, timeout=120.0)
        observer.spin_for(1.0)
        begin = observer.clock[-1]
        observer.spin_for(duration)
        end = observer.clock[-1]
    finally:
        stop(process, stop_timeout)
        observer.close()
    factor = (end[1] - begin[1]) / (end[0] - begin[0])
    return {'real-time factor': factor, 'samples published per s': factor * rate}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--duration', type=float, default=30.0,
                        help='real-time run, after warm-up [s] (default: %(default)s)')
    parser.add_argument('--rate', type=float, default=1000.0,
                        help='publish rate of the real-time run [Hz] (default: %(default)s)')
    parser.add_argument('--free-run', type=float, default=10.0,
                        help='free-run measurement [s] (default: %(default)s)')
    parser.add_argument('--fifo', type=int, default=0, metavar='PRIORITY',
                        help='run the real-time run (the node and this subscriber) under '
                             'SCHED_FIFO at this priority (needs CAP_SYS_NICE); default: '
                             'normal scheduling')
    args = parser.parse_args()
    with tempfile.TemporaryFile() as log:
        print(f'load average before: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores')
        figures = real_time(args.duration, args.rate, log, args.fifo)
        scheduling = f', SCHED_FIFO {args.fifo}' if args.fifo else ''
        print(f'real-time factor 1, {args.rate:g} Hz, {args.duration:g} s{scheduling} '
              f'(load average now {os.getloadavg()[0]:.2f}):')
        for name, value in figures.items():
            print(f'  {name:32s} {value:12.4g}')
        figures = free_run(args.free_run, 100.0, log)
        print(f'free-run, 100 Hz, {args.free_run:g} s '
              f'(load average now {os.getloadavg()[0]:.2f}):')
        for name, value in figures.items():
            print(f'  {name:32s} {value:12.4g}')
    return 0


if __name__ == '__main__':
    sys.exit(main())

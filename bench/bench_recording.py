"""
Cost of recording and of the live view: the sim node with record.path and rerun.mode save.

Runs the installed ``sim`` (``$PENDIMPACT_INSTALL`` or ./install) in a domain and
namespace of its own, observed over DDS from this process (``/clock``, ``/diagnostics``
only, so that the figures are the node's and not a subscriber's):

1. Real-time factor 1, 1000 Hz publication, recording to MCAP and the Rerun view saved
   to an .rrd, for ``--duration`` s (30) after a warm-up: the share of ticks on time,
   from the node's own counters (as bench_node.py counts them), and how many samples
   the log holds against those published; then the same run without either.
2. Free-run (real-time factor 0) at ``--free-rate`` Hz (100), with recording and
   without: the real-time factor reached, from ``/clock``, and their ratio.
3. MCAP bytes per simulated hour at 1000 Hz: from the log of run 1, and from
   ``simulate --record`` of ``--offline`` simulated seconds (600) at 1000 Hz.

    source install/setup.bash && .venv/bin/python bench/bench_recording.py

Targets (issue 4): ticks on time >= 99.9 %; free-run with recording >= 0.8 of without.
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
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

REPO = Path(__file__).resolve().parent.parent
DOMAIN = random.SystemRandom().randrange(1, 102)
NAMESPACE = f'/bench_recording_{os.getpid()}'
NODE = 'pendimpact_sim'
HOUR = 3600.0


def program(name: str) -> Path:
    install = Path(os.environ.get('PENDIMPACT_INSTALL', REPO / 'install'))
    path = install / 'lib' / 'pendimpact_ros' / name
    if not path.is_file():
        sys.exit(f'bench_recording: {path} is missing: run tools/bootstrap setup first')
    return path


def start(log: Any, *parameters: str) -> subprocess.Popen[bytes]:
    config = REPO / 'config' / 'paper_single.yaml'
    args = [str(program('sim')), '--ros-args', '--params-file', str(config),
            '-r', f'__ns:={NAMESPACE}']
    for parameter in parameters:
        args += ['-p', parameter]
    env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               CI='1')
    return subprocess.Popen(args, stdout=log, stderr=subprocess.STDOUT, env=env)


def stop(process: subprocess.Popen[bytes]) -> None:
    process.send_signal(signal.SIGINT)
    try:
        process.wait(timeout=60)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()


class Observer:
    """This process's node: /clock and the node's diagnostics counters."""

    def __init__(self) -> None:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=DOMAIN)
        self.node = Node('bench_recording', namespace=NAMESPACE, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.clock: list[tuple[int, int]] = []           # wall, sim [ns]
        self.counters: list[dict[str, str]] = []
        profile = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.node.create_subscription(Clock, '/clock', self._on_clock, profile)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, 10)

    def _on_clock(self, msg: Clock) -> None:
        self.clock.append((time.monotonic_ns(),
                           msg.clock.sec * 1_000_000_000 + msg.clock.nanosec))

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.hardware_id == f'{NAMESPACE}/{NODE}':
                self.counters.append({v.key: v.value for v in status.values})

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.05)

    def spin_until(self, done: Any, timeout: float) -> None:
        end = time.monotonic() + timeout
        while not done():
            if time.monotonic() > end:
                sys.exit('bench_recording: the node did not start (see its log)')
            self.executor.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def outputs(folder: Path, tag: str) -> tuple[Path, Path, list[str]]:
    log, views = folder / f'{tag}.mcap', folder / f'{tag}.rrd'
    return log, views, [f'record.path:={log}', 'rerun.mode:=save', f'rerun.path:={views}']


def real_time(duration: float, rate: float, log: Any, extra: list[str]) -> dict[str, float]:
    observer = Observer()
    process = start(log, f'sim.publish_rate:={rate}', 'sim.real_time_factor:=1.0', *extra)
    try:
        observer.spin_until(lambda: len(observer.counters) >= 2, timeout=120.0)
        observer.spin_for(2.0)                       # warm-up
        first = observer.counters[-1]
        observer.spin_for(duration)
        observer.spin_for(1.2)                       # one more diagnostics message
        last = observer.counters[-1]
    finally:
        stop(process)
        observer.close()

    def delta(key: str) -> int:
        return int(last[key]) - int(first[key])

    ticks, overruns, backlog = delta('ticks'), delta('overruns'), delta('backlog_ticks')
    return {
        'node ticks': float(ticks),
        'node overruns': float(overruns),
        'node backlog ticks': float(backlog),
        'ticks on time [%]': 100.0 * (1.0 - (overruns + backlog) / max(ticks + overruns, 1)),
        'measured real-time factor': float(last['real_time_factor_measured']),
        'sim time at the end [s]': float(last['sim_time']),
    }


def free_run(duration: float, rate: float, log: Any, extra: list[str]) -> float:
    observer = Observer()
    process = start(log, f'sim.publish_rate:={rate}', 'sim.real_time_factor:=0.0', *extra)
    try:
        observer.spin_until(lambda: len(observer.clock) > 10, timeout=120.0)
        observer.spin_for(1.0)
        begin = observer.clock[-1]
        observer.spin_for(duration)
        end = observer.clock[-1]
    finally:
        stop(process)
        observer.close()
    return (end[1] - begin[1]) / (end[0] - begin[0])


def log_figures(path: Path) -> tuple[int, float, int]:
    """Return (joint_states messages, simulated seconds covered, file bytes) of a log."""
    from mcap.reader import make_reader

    with open(path, 'rb') as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None and summary.statistics is not None
    channel = next(c.id for c in summary.channels.values() if c.topic.endswith('/joint_states'))
    stats = summary.statistics
    span = (stats.message_end_time - stats.message_start_time) / 1e9
    return stats.channel_message_counts[channel], span, path.stat().st_size


def show(title: str, figures: dict[str, float]) -> None:
    print(f'{title} (load average now {os.getloadavg()[0]:.2f}):')
    for name, value in figures.items():
        print(f'  {name:34s} {value:14.6g}')


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--duration', type=float, default=30.0,
                        help='real-time runs, after warm-up [s] (default: %(default)s)')
    parser.add_argument('--rate', type=float, default=1000.0,
                        help='publish rate of the real-time runs [Hz] (default: %(default)s)')
    parser.add_argument('--free-run', type=float, default=10.0,
                        help='free-run measurements [s] (default: %(default)s)')
    parser.add_argument('--free-rate', type=float, default=100.0,
                        help='publish rate of the free runs [Hz] (default: %(default)s)')
    parser.add_argument('--offline', type=float, default=600.0,
                        help='simulated seconds of the simulate --record run (default: '
                             '%(default)s)')
    args = parser.parse_args()
    print(f'load average before: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores')
    with tempfile.TemporaryFile() as log, tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        mcap, rrd, extra = outputs(folder, 'realtime')
        figures = real_time(args.duration, args.rate, log, extra)
        messages, span, size = log_figures(mcap)
        figures.update({
            'joint_states in the log': float(messages),
            'samples published (sim time x rate)': figures['sim time at the end [s]']
            * args.rate + 1,
            'MCAP bytes per simulated hour': size / span * HOUR,
            '.rrd bytes per simulated hour': rrd.stat().st_size / span * HOUR,
        })
        show(f'real-time factor 1, {args.rate:g} Hz, {args.duration:g} s, recording and '
             'Rerun save on', figures)
        show(f'real-time factor 1, {args.rate:g} Hz, {args.duration:g} s, neither',
             real_time(args.duration, args.rate, log, []))
        mcap, _, _ = outputs(folder, 'freerun')
        with_recording = free_run(args.free_run, args.free_rate, log, [f'record.path:={mcap}'])
        without = free_run(args.free_run, args.free_rate, log, [])
        show(f'free-run, {args.free_rate:g} Hz, {args.free_run:g} s', {
            'real-time factor, recording': with_recording,
            'real-time factor, not recording': without,
            'ratio (target >= 0.8)': with_recording / without,
        })
        offline = folder / 'offline.mcap'
        begin = time.perf_counter()
        config = REPO / 'config' / 'paper_single.yaml'
        done = subprocess.run([str(program('simulate')), str(config), '--duration',
                               str(args.offline), '--record', str(offline),
                               '--sample-rate', '1000'], capture_output=True, text=True,
                              check=False)
        wall = time.perf_counter() - begin
        if done.returncode != 0:
            sys.exit(f'bench_recording: simulate failed: {done.stderr}')
        messages, span, size = log_figures(offline)
        show(f'simulate --record, {args.offline:g} s at 1000 Hz', {
            'joint_states in the log': float(messages),
            'MCAP bytes per simulated hour': size / span * HOUR,
            'wall time [s]': wall,
        })
    return 0


if __name__ == '__main__':
    sys.exit(main())

"""
Real time: the sim node's timing thread against a trivial rclpy node's 1 kHz timer.

In one run, quiet and then under an artificial load:

1. How a thread wakes at 1 kHz, three ways (``--wakes`` wake-ups each, in this process):
   ``time.sleep`` of the time left, ``clock_nanosleep`` to an absolute deadline with
   the default timer slack (50 us), and the same with a timer slack of 1 ns (what
   pendimpact_ros.node.timing does): lateness of each wake-up after its deadline.
2. The installed ``sim`` at 1000 Hz, real-time factor 1, and a trivial rclpy node (this
   script with ``--peer``: a SingleThreadedExecutor spinning a 1 kHz timer whose
   callback publishes the slot it stands for), each in a process of its own, both at
   once, observed from this process over DDS for ``--duration`` s. For each: the share
   of samples published within one period of their due time, and the slots lost. A
   message's lateness is its DDS source timestamp (written when its publisher
   published it) minus the time it was due: sample k's k / rate, the peer's timer slot,
   the earliest message of each stream setting the zero, so that the two streams are
   measured the same way. The sim node never skips a sample (a late one is published
   late); the timer skips the slots it missed, so that its messages are never more than
   a period late by construction: a slot is served on time when its message was
   published within one period of it, and missed when lost or late.

"Under load" runs ``--load`` processes (default: one per core) that spin on the CPU
for the whole measurement. The load average is printed with each figure: on a shared
machine the figures say as much about the neighbours as about the nodes.

    source install/setup.bash && .venv/bin/python bench/bench_timing.py [--duration S]
        [--load N] [--fifo PRIORITY]

``--fifo P`` runs the sim node with ``sim.realtime_priority:=P`` and the peer under
``chrt --fifo P`` (both need CAP_SYS_NICE).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
import random
import signal
import struct
import subprocess
import sys
import tempfile
import threading
import time
from typing import Any, Callable, Sequence

import numpy as np

REPO = Path(__file__).resolve().parent.parent
DOMAIN = random.SystemRandom().randrange(1, 102)
NAMESPACE = f'/bench_timing_{os.getpid()}'
RATE = 1000.0
PEER_TOPIC = 'peer_slots'
STAMP = struct.Struct('<iI')


# -- 1. waking up at 1 kHz ---------------------------------------------------------------

def wake_lateness(sleep: Callable[[int], None], wakes: int, *, slack_ns: int | None
                  ) -> np.ndarray:
    """Return the lateness [ns] of ``wakes`` wake-ups at 1 kHz by ``sleep(deadline)``."""
    from pendimpact_ros.node.timing import set_timer_slack

    late: list[int] = []

    def run() -> None:
        if slack_ns is not None:
            set_timer_slack(slack_ns)
        period = round(1e9 / RATE)
        deadline = time.monotonic_ns() + period
        for _ in range(wakes):
            sleep(deadline)
            late.append(time.monotonic_ns() - deadline)
            deadline += period

    thread = threading.Thread(target=run)    # timer slack is per thread
    thread.start()
    thread.join()
    return np.array(late, dtype=np.int64)


def wake_figures(wakes: int) -> dict[str, np.ndarray]:
    from pendimpact_ros.node.timing import sleep_relative_until, sleep_until

    with open('/proc/self/timerslack_ns') as f:
        default_slack = int(f.read())
    return {
        'time.sleep(left)': wake_lateness(sleep_relative_until, wakes, slack_ns=None),
        f'clock_nanosleep abs, slack {default_slack // 1000} us':
            wake_lateness(sleep_until, wakes, slack_ns=None),
        'clock_nanosleep abs, slack 1 ns': wake_lateness(sleep_until, wakes, slack_ns=1),
    }


def print_wakes(figures: dict[str, np.ndarray]) -> None:
    print(f'  {"wake-ups at 1 kHz":36s} {"p50 us":>8s} {"p99 us":>8s} {"max us":>8s} '
          f'{"> 100 us":>9s}')
    for name, late in figures.items():
        print(f'  {name:36s} {np.percentile(late, 50) / 1e3:8.1f} '
              f'{np.percentile(late, 99) / 1e3:8.1f} {late.max() / 1e3:8.1f} '
              f'{100.0 * np.mean(late > 100_000):8.2f}%')


# -- 2. the sim node and the peer ----------------------------------------------------------

def peer_main(rate: float) -> int:
    """Run the trivial rclpy node: a timer at ``rate`` whose callback publishes its slot."""
    import rclpy
    from rclpy.clock import Clock, ClockType
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.node import Node
    from std_msgs.msg import Header

    rclpy.init()
    node = Node('peer_timer', namespace=peer_namespace())
    publisher = node.create_publisher(Header, PEER_TOPIC, 1000)
    message = Header()
    period_ns = round(1e9 / rate)
    timer: Any = None

    def on_timer() -> None:
        # The slot this call stands for: the next call's time minus one period.
        slot = time.monotonic_ns() + timer.time_until_next_call() - period_ns
        message.stamp.sec, message.stamp.nanosec = divmod(slot, 1_000_000_000)
        publisher.publish(message)

    timer = node.create_timer(period_ns / 1e9, on_timer,
                              clock=Clock(clock_type=ClockType.STEADY_TIME))
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def peer_namespace() -> str:
    return os.environ.get('BENCH_TIMING_NAMESPACE', NAMESPACE)


def environment() -> dict[str, str]:
    return dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN),
                ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', BENCH_TIMING_NAMESPACE=NAMESPACE,
                CI='1')


def program(name: str = 'sim') -> Path:
    install = Path(os.environ.get('PENDIMPACT_INSTALL', REPO / 'install'))
    path = install / 'lib' / 'pendimpact_ros' / name
    if not path.is_file():
        sys.exit(f'bench: {path} is missing: run tools/bootstrap setup first')
    return path


def normal_priority() -> None:
    """Run a child at normal priority: a child inherits this process's SCHED_FIFO."""
    os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))


def start_sim(log: Any, priority: int) -> subprocess.Popen[bytes]:
    args = [str(program()), '--ros-args', '--params-file',
            str(REPO / 'config' / 'paper_single.yaml'), '-r', f'__ns:={NAMESPACE}',
            '-p', f'sim.publish_rate:={RATE}', '-p', 'sim.real_time_factor:=1.0',
            '-p', f'sim.realtime_priority:={priority}']
    return subprocess.Popen(args, stdout=log, stderr=subprocess.STDOUT, env=environment(),
                            preexec_fn=normal_priority)


def start_peer(log: Any, priority: int) -> subprocess.Popen[bytes]:
    args = [sys.executable, str(Path(__file__).resolve()), '--peer']
    if priority:
        args = ['chrt', '--fifo', str(priority), *args]
    return subprocess.Popen(args, stdout=log, stderr=subprocess.STDOUT, env=environment(),
                            preexec_fn=normal_priority)


class Observer:
    """This process's node: the sim's joint_states and the peer's slots, with DDS stamps."""

    def __init__(self) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Header

        self._rclpy = rclpy
        self.context = Context()
        rclpy.init(context=self.context, domain_id=DOMAIN)
        self.node = Node('bench_timing', namespace=NAMESPACE, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.recording = False
        # (nominal time [ns]: sample stamp or timer slot, DDS source timestamp [ns])
        self.sim: list[tuple[int, int]] = []
        self.peer: list[tuple[int, int]] = []
        # Deep queues and raw messages, so that this process loses nothing even when the
        # load holds it up: a message it loses would count as a slot the node lost.
        profile = QoSProfile(depth=30000, reliability=ReliabilityPolicy.RELIABLE)
        self.node.create_subscription(JointState, 'joint_states',
                                      lambda m, i: self._take(self.sim, m, i), profile,
                                      raw=True)
        self.node.create_subscription(Header, PEER_TOPIC,
                                      lambda m, i: self._take(self.peer, m, i), profile,
                                      raw=True)

    def _take(self, into: list[tuple[int, int]], cdr: bytes, info: dict[str, Any]) -> None:
        if self.recording:
            # Both messages begin with a std_msgs/Header: after the 4-byte CDR
            # encapsulation, stamp.sec (int32) and stamp.nanosec (uint32).
            sec, nanosec = STAMP.unpack_from(cdr, 4)
            into.append((sec * 1_000_000_000 + nanosec, info['source_timestamp']))

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.05)

    def measure(self, seconds: float) -> tuple[np.ndarray, np.ndarray]:
        """Record both streams for ``seconds``; return them (and forget them)."""
        self.sim, self.peer = [], []
        self.recording = True
        self.spin_for(0.5)      # what was queued before
        begin = time.time_ns()  # of the clock of the DDS source timestamps
        self.spin_for(seconds)
        end = time.time_ns()
        self.spin_for(0.5)      # what was on its way
        self.recording = False

        def window(stream: list[tuple[int, int]]) -> np.ndarray:
            array = np.array(stream, dtype=np.int64).reshape(-1, 2)
            return array[(array[:, 1] >= begin) & (array[:, 1] < end)]
        return window(self.sim), window(self.peer)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self._rclpy.try_shutdown(context=self.context)


def stream_figures(stream: np.ndarray, period_ns: float) -> dict[str, float]:
    """Return the share on time, the slots lost and the lateness of one stream."""
    nominal, source = stream[:, 0], stream[:, 1]
    index = np.round((nominal - nominal.min()) / period_ns).astype(np.int64)
    offset = source - nominal
    lateness = offset - offset.min()
    on_time = lateness <= period_ns
    slots = int(index.max()) + 1
    lost = slots - len(np.unique(index))
    return {
        'slots': float(slots),
        'messages': float(len(stream)),
        'within one period [%]': 100.0 * float(np.mean(on_time)),
        'slots lost [%]': 100.0 * lost / slots,
        'slots served on time [%]': 100.0 * float(np.sum(on_time)) / slots,
        'lateness p50 [ms]': float(np.percentile(lateness, 50)) / 1e6,
        'lateness p99 [ms]': float(np.percentile(lateness, 99)) / 1e6,
        'lateness max [ms]': float(lateness.max()) / 1e6,
    }


def print_streams(sim: dict[str, float], peer: dict[str, float]) -> None:
    print(f'  {"":28s} {"sim node":>12s} {"rclpy timer":>12s}')
    for name in sim:
        print(f'  {name:28s} {sim[name]:12.4g} {peer[name]:12.4g}')
    # A slot is missed when it is lost or its message is more than one period late.
    missed_sim = 100.0 - sim['slots served on time [%]']
    missed_peer = 100.0 - peer['slots served on time [%]']
    ratio = missed_peer / missed_sim if missed_sim > 0 else float('inf')
    print(f'  slots missed (lost or late): sim {missed_sim:.3g} %, timer {missed_peer:.3g} %: '
          f'timer / sim = {ratio:.3g}')


def cpu_seconds(pid: int) -> float:
    """Return the CPU time process ``pid`` has used so far [s] (Linux /proc)."""
    with open(f'/proc/{pid}/stat') as f:
        fields = f.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def start_load(count: int) -> list[subprocess.Popen[bytes]]:
    return [subprocess.Popen([sys.executable, '-c', 'while True: pass'],
                             preexec_fn=normal_priority) for _ in range(count)]


def stop(process: subprocess.Popen[bytes], sig: int = signal.SIGINT) -> None:
    process.send_signal(sig)
    try:
        process.wait(timeout=20)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()


def load() -> str:
    one, five, _ = os.getloadavg()
    return f'load average {one:.2f} (5 min {five:.2f}) on {os.cpu_count()} cores'


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--duration', type=float, default=20.0,
                        help='each measurement, quiet and loaded [s] (default: %(default)s)')
    parser.add_argument('--load', type=int, default=os.cpu_count() or 1,
                        help='busy processes for the loaded case (default: one per core)')
    parser.add_argument('--wakes', type=int, default=2000,
                        help='wake-ups of each sleeping method (default: %(default)s)')
    parser.add_argument('--fifo', type=int, default=0, metavar='PRIORITY',
                        help='SCHED_FIFO priority of both nodes (default: normal scheduling)')
    parser.add_argument('--peer', action='store_true', help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.peer:
        return peer_main(RATE)
    # A SIGTERM (a timeout's) still stops the nodes and the load this started.
    signal.signal(signal.SIGTERM, lambda *_: sys.exit('bench_timing: terminated'))
    period = 1e9 / RATE
    with tempfile.TemporaryFile() as log:
        print(f'before: {load()}')
        if args.fifo:
            # This process too, so that what it receives is the nodes' timing, not its own
            # wait for a core.
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(args.fifo))
        observer = Observer()
        sim = start_sim(log, args.fifo)
        peer = start_peer(log, args.fifo)
        busy: list[subprocess.Popen[bytes]] = []
        try:
            observer.recording = True
            end = time.monotonic() + 120.0
            while not (observer.sim and observer.peer):
                if time.monotonic() > end or sim.poll() is not None or peer.poll() is not None:
                    log.seek(0)
                    sys.exit('bench_timing: a node did not start:\n'
                             + log.read().decode(errors='replace'))
                observer.spin_for(0.1)
            observer.spin_for(3.0)                       # warm-up
            observer.recording = False
            for case in ('quiet', 'loaded'):
                if case == 'loaded':
                    busy = start_load(args.load)
                    observer.spin_for(2.0)
                wakes = wake_figures(args.wakes)
                cpu = cpu_seconds(sim.pid), cpu_seconds(peer.pid), time.monotonic()
                sim_stream, peer_stream = observer.measure(args.duration)
                wall = time.monotonic() - cpu[2]
                sim_cpu = (cpu_seconds(sim.pid) - cpu[0]) / wall
                peer_cpu = (cpu_seconds(peer.pid) - cpu[1]) / wall
                extra = f', {args.load} busy processes' if case == 'loaded' else ''
                fifo = f', SCHED_FIFO {args.fifo}' if args.fifo else ''
                print(f'{case}{extra}{fifo}: {load()}')
                print_wakes(wakes)
                print(f'  1000 Hz for {args.duration:g} s, both nodes at once:')
                print_streams(stream_figures(sim_stream, period),
                              stream_figures(peer_stream, period))
                print(f'  CPU: sim node {100 * sim_cpu:.0f} % of a core, rclpy timer '
                      f'{100 * peer_cpu:.0f} %')
        finally:
            for process in busy:
                stop(process, signal.SIGKILL)
            stop(sim)
            stop(peer)
            observer.close()
        log.seek(0)
        warnings = [line for line in log.read().decode(errors='replace').splitlines()
                    if 'WARN' in line or 'ERROR' in line]
        for line in warnings[:5]:
            print(f'node log: {line}')
    return 0


if __name__ == '__main__':
    sys.exit(main())

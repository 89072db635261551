"""
Cost of the live Foxglove session: the node's ticks on time at 1 kHz, server on and off.

Runs the installed ``sim`` (as bench_node.py does: its own domain and namespace,
real-time factor 1, ``sim.publish_rate`` 1000 Hz) three times per round, in one run:

* ``foxglove.mode: off``;
* ``foxglove.mode: serve``, with a WebSocket client of this process (its own thread,
  Foxglove's protocol) subscribed to every channel the server advertises, so that the
  server encodes and sends the state (joint_states, main_mass/accel, /tf) at
  ``foxglove.max_rate`` (100 Hz: every tenth sample), the impacts and /diagnostics;
* the same with ``foxglove.max_rate: 0``: the state at every sample, 1000 Hz.

For each it reports, from the node's own counters over ``--duration`` s after a warm-up,
the share of ticks on time (a tick is late when a timer slot passes without it, or when
it runs out of budget with samples due), and for the session what the client received
and what the server dropped. Then the ratios serve/off of the ticks on time and of the
late ticks, over all rounds. The machine's load average is printed with the figures: on a
shared machine they say as much about the neighbours as about the node.

    source install/setup.bash && .venv/bin/python bench/bench_foxglove.py [--duration S]
        [--rounds N]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
from pathlib import Path
import socket
import struct
import sys
import tempfile
import threading
import time
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))  # PYTHONSAFEPATH leaves it out

from bench_node import NAMESPACE, NODE, Observer, start, stop  # noqa: E402, I100
from websockets.sync.client import connect  # noqa: E402, I100
from websockets.typing import Subprotocol  # noqa: E402

RATE = 1000.0


class Client:
    """A Foxglove protocol client in a thread: subscribes to everything, counts frames."""

    def __init__(self, url: str) -> None:
        self._stack = contextlib.ExitStack()
        self.ws = self._stack.enter_context(connect(
            url, subprotocols=[Subprotocol('foxglove.sdk.v1'),
                               Subprotocol('foxglove.websocket.v1')],
            open_timeout=30, max_size=None))
        self.messages: dict[str, int] = {}
        self._topics: dict[int, str] = {}
        self._stop = False
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop:
            try:
                frame = self.ws.recv(timeout=0.2)
            except TimeoutError:
                continue
            except Exception:  # noqa: B902 - the server went away: the run is over
                return
            if isinstance(frame, str):
                message = json.loads(frame)
                if message['op'] == 'advertise':
                    subscriptions = []
                    for channel in message['channels']:
                        self._topics[channel['id']] = channel['topic']
                        subscriptions.append({'id': channel['id'], 'channelId': channel['id']})
                    self.ws.send(json.dumps({'op': 'subscribe',
                                             'subscriptions': subscriptions}))
            elif frame[0] == 0x01:
                (subscription,) = struct.unpack_from('<I', frame, 1)
                topic = self._topics.get(subscription, '?')
                self.messages[topic] = self.messages.get(topic, 0) + 1

    def close(self) -> None:
        self._stop = True
        self._thread.join(timeout=2.0)
        self._stack.close()


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(('127.0.0.1', 0))
        return int(probe.getsockname()[1])


#: The runs of a round: name -> the node's -p parameters.
MODES = {
    'off': [],
    'serve': ['foxglove.mode:=serve'],
    'serve, every sample': ['foxglove.mode:=serve', 'foxglove.max_rate:=0'],
}


def run(duration: float, log: Any, mode: str) -> dict[str, float]:
    """Run the node at 1 kHz for ``duration`` s in ``mode``; return its tick figures."""
    port = free_port()
    serve = mode != 'off'
    extra = [*MODES[mode], f'foxglove.port:={port}'] if serve else []
    observer = Observer(state=False)
    process = start(log, f'sim.publish_rate:={RATE}', 'sim.real_time_factor:=1.0', *extra)
    client = None
    try:
        observer.spin_until(lambda: len(observer.counters) >= 2, timeout=120.0)
        if serve:
            client = Client(f'ws://127.0.0.1:{port}')
        observer.spin_for(3.0)                       # warm-up, discovery, subscriptions
        first = observer.counters[-1][1]
        before = dict(client.messages) if client else {}
        observer.spin_for(duration)
        observer.spin_for(1.2)                       # one more diagnostics message
        last = observer.counters[-1][1]
        after = dict(client.messages) if client else {}
        session = _session_status(observer) if serve else {}
    finally:
        if client is not None:
            client.close()
        stop(process)
        observer.close()

    def delta(key: str) -> int:
        return int(last[key]) - int(first[key])

    ticks, overruns, backlog = delta('ticks'), delta('overruns'), delta('backlog_ticks')
    late = overruns + backlog
    figures = {
        'node ticks': float(ticks),
        'timer slots': float(ticks + overruns),
        'late ticks': float(late),
        'ticks on time [%]': 100.0 * (1.0 - late / max(ticks + overruns, 1)),
        'tick lateness max [ms]': float(last['tick_lateness_max_ms']),
        'measured real-time factor': float(last['real_time_factor_measured']),
    }
    if serve:
        received = after.get(f'{NAMESPACE}/joint_states', 0) - before.get(
            f'{NAMESPACE}/joint_states', 0)
        figures['joint_states received by the app per s'] = received / (duration + 1.2)
        figures['messages received by the app'] = float(sum(after.values()))
        figures['outputs dropped by the session'] = float(session.get('dropped_batches', 0))
    return figures


def _session_status(observer: Observer) -> dict[str, Any]:
    # bench_node's observer keeps the node's own status only; read the session's from the
    # diagnostics topic once more.
    from diagnostic_msgs.msg import DiagnosticArray

    found: dict[str, Any] = {}

    def take(msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name == f'{NAMESPACE}/{NODE}: foxglove server':
                found.update({v.key: v.value for v in status.values})

    subscription = observer.node.create_subscription(DiagnosticArray, '/diagnostics', take, 10)
    end = time.monotonic() + 3.0
    while not found and time.monotonic() < end:
        observer.executor.spin_once(timeout_sec=0.1)
    observer.node.destroy_subscription(subscription)
    return {k: int(v) if v.isdigit() else v for k, v in found.items()}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--duration', type=float, default=20.0,
                        help='measured time of each run [s] (default: %(default)s)')
    parser.add_argument('--rounds', type=int, default=1,
                        help='rounds of (off, serve, serve every sample), interleaved '
                             '(default: %(default)s)')
    args = parser.parse_args()
    totals = {mode: [0.0, 0.0] for mode in MODES}   # late ticks, timer slots
    with tempfile.TemporaryFile() as log:
        print(f'load average before: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores')
        for round_ in range(args.rounds):
            for mode in MODES:
                figures = run(args.duration, log, mode)
                print(f'round {round_ + 1}, foxglove {mode}, {RATE:g} Hz, {args.duration:g} s '
                      f'(load average now {os.getloadavg()[0]:.2f}):')
                for name, value in figures.items():
                    print(f'  {name:40s} {value:12.4g}')
                totals[mode][0] += figures['late ticks']
                totals[mode][1] += figures['timer slots']
    on_time = {m: 100.0 * (1.0 - late / max(n, 1.0)) for m, (late, n) in totals.items()}
    for mode in MODES:
        if mode == 'off':
            continue
        late_off, late_on = totals['off'][0], totals[mode][0]
        print(f'{mode} / off: ticks on time {on_time[mode]:.3f} % / {on_time["off"]:.3f} % '
              f'= {on_time[mode] / max(on_time["off"], 1e-9):.4f}; late ticks '
              f'{late_on:g} / {late_off:g}' + (f' = {late_on / late_off:.2f}' if late_off else ''))
    print(f'load average after: {os.getloadavg()[0]:.2f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())

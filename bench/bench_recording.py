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
import subprocess
import sys
import tempfile
import time

# The node is started, observed and stopped as bench_node.py does it.
sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_node import free_run, program, real_time, REPO  # noqa: E402

HOUR = 3600.0
# Writers flush and close their files after SIGINT: give them the time.
STOP_TIMEOUT = 60.0


def outputs(folder: Path, tag: str) -> tuple[Path, Path, list[str]]:
    log, views = folder / f'{tag}.mcap', folder / f'{tag}.rrd'
    return log, views, [f'record.path:={log}', 'rerun.mode:=save', f'rerun.path:={views}']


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
        figures = real_time(args.duration, args.rate, log, extra=extra, state=False,
                            stop_timeout=STOP_TIMEOUT)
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
             real_time(args.duration, args.rate, log, state=False,
                       stop_timeout=STOP_TIMEOUT))
        mcap, _, _ = outputs(folder, 'freerun')
        with_recording = free_run(args.free_run, args.free_rate, log,
                                  extra=[f'record.path:={mcap}'],
                                  stop_timeout=STOP_TIMEOUT)['real-time factor']
        without = free_run(args.free_run, args.free_rate, log)['real-time factor']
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

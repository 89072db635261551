"""
Is the recorder's bulk encoder still needed? rosbags' serializer per message against it.

The recorder encodes the four state messages of every sample (joint_states,
main_mass/accel, /tf, /clock) in bulk: :class:`~pendimpact_ros.recording.bulk_cdr.FixedLayout`
fills a template with numpy. The alternative is rosbags' typestore: build each message and
``serialize_cdr`` it. Both run here on the same samples (a simulated run of the single
absorber), the bytes are checked equal, and the cost per sample is printed with the
ratio. What it is measured against: a free-running node at 100 Hz publishes about 58,000
samples a second (bench_recording.py), a budget of about 17 us a sample for the writer,
which has a core of its own; ``simulate --record`` pays the encoding in its own time.

    source install/setup.bash && .venv/bin/python bench/bench_cdr.py
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from typing import Callable

from pendimpact_ros.core.params import Params
from pendimpact_ros.core.simulator import Simulator
from pendimpact_ros.recording.recorder import MessageFactory

RATE = 1000.0


def best_of(repeats: int, work: Callable[[], object]) -> float:
    """Return the shortest wall time [s] of ``repeats`` runs of ``work``."""
    times = []
    for _ in range(repeats):
        begin = time.perf_counter()
        work()
        times.append(time.perf_counter() - begin)
    return min(times)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--samples', type=int, default=5000,
                        help='samples encoded per run (default: %(default)s)')
    parser.add_argument('--repeats', type=int, default=3,
                        help='runs of each, the best counts (default: %(default)s)')
    args = parser.parse_args()
    print(f'load average before: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores')
    params = Params({'absorber.type': 'single'})
    samples = Simulator(params, sample_rate=RATE).advance_to((args.samples - 1) / RATE).samples
    rows, t_ns = samples.data, samples.t_ns
    factory = MessageFactory(params)
    state, tf = factory.state_encoder, factory.tf

    def per_message() -> list[list[bytes]]:
        # Build each message of the store's classes and serialize it, row by row.
        transforms = tf.columns(rows)
        out: list[list[bytes]] = [[], [], [], []]
        for i, row in enumerate(rows.tolist()):
            t = int(t_ns[i])
            values = {str(c): v for c, v in enumerate(row)}
            out[0].append(state.joint_state_message(values, t))
            out[1].append(state.accel_message(values, t))
            out[2].append(tf.message({k: float(v[i]) for k, v in transforms.items()}, t))
            out[3].append(state.clock_message(values, t))
        return out

    def bulk() -> list[list[bytes]]:
        return factory.state(rows, t_ns)

    if per_message() != bulk():
        sys.exit('bench_cdr: the two encodings differ')
    slow = best_of(args.repeats, per_message)
    fast = best_of(args.repeats, bulk)
    n = len(rows)
    print(f'{n} samples of 4 messages (load average now {os.getloadavg()[0]:.2f}):')
    print(f'  rosbags serialize_cdr per message  {slow / n * 1e6:8.2f} us a sample')
    print(f'  bulk (FixedLayout)                 {fast / n * 1e6:8.2f} us a sample')
    print(f'  ratio per message / bulk           {slow / fast:8.1f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())

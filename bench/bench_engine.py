"""
Speed of the engine against the scipy peer, on the paper's single-stop case.

Both integrate 300 s from rest (Fig. 5: Omega = lambda = 1.5, omega = 0.75, mu = 0.04,
r = 0.6). Each runs at the loosest tolerance of a ladder at which its a_ss is within
1e-6 (relative) of a tight-tolerance solution, so that equal accuracy is compared; then
the best of several repeats is timed, in this process, pinned to one core, after a
warm-up (process start and numba's cache load excluded).

    .venv/bin/python bench/bench_engine.py [--repeats N] [--json]

Targets (issue 2): real-time factor >= 1e5 on one core and >= 50 times the peer.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import sys
import time
from typing import Callable

sys.path.insert(0, str(Path(__file__).resolve().parent))

from peer_scipy import simulate_peer  # noqa: E402
from pendimpact_ros.core.params import Params  # noqa: E402
from pendimpact_ros.core.simulator import Simulator  # noqa: E402

DURATION = 300.0
PERIODS = 20
ACCURACY = 1e-6
LADDER = (1e-5, 3e-6, 1e-6, 3e-7, 1e-7, 3e-8, 1e-8, 3e-9, 1e-9, 1e-10)


def engine(rtol: float) -> Callable[[], float]:
    """Return a function that runs the engine once and gives its a_ss [m]."""
    params = Params({'model.rtol': rtol, 'model.atol': rtol * 1e-3})
    return lambda: Simulator(params).run(DURATION, steady_periods=PERIODS).metrics.a_ss


def peer(rtol: float) -> Callable[[], float]:
    """Return a function that runs the scipy peer once and gives its a_ss [m]."""
    return lambda: float(simulate_peer(duration=DURATION, steady_periods=PERIODS, rtol=rtol,
                                       atol=rtol * 1e-3)['a_ss'])


def best_time(run: Callable[[], float], repeats: int) -> float:
    """Return the shortest wall time of ``repeats`` calls [s]."""
    best = float('inf')
    for _ in range(repeats):
        start = time.perf_counter()
        run()
        best = min(best, time.perf_counter() - start)
    return best


def loosest(make: Callable[[float], Callable[[], float]], reference: float) -> float:
    """Return the loosest rtol of LADDER whose a_ss is within ACCURACY of reference."""
    for rtol in LADDER:
        if abs(make(rtol)() / reference - 1.0) <= ACCURACY:
            return rtol
    raise SystemExit('no tolerance of the ladder reaches the accuracy')


def main() -> int:
    """Measure and print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--repeats', type=int, default=20, help='timed runs of the engine')
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    args = parser.parse_args()
    if hasattr(os, 'sched_setaffinity'):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    engine(1e-9)()                                   # warm-up: numba's cache load
    ref_engine = engine(1e-13)()
    ref_peer = float(simulate_peer(duration=DURATION, steady_periods=PERIODS, rtol=1e-13,
                                   atol=1e-16)['a_ss'])
    # The two independent implementations must agree before their speeds mean anything.
    agreement = abs(ref_peer / ref_engine - 1.0)
    rtol_engine = loosest(engine, ref_engine)
    rtol_peer = loosest(peer, ref_engine)
    t_engine = best_time(engine(rtol_engine), args.repeats)
    t_peer = best_time(peer(rtol_peer), max(3, args.repeats // 10))
    figures = {
        'a_ss_reference_engine': ref_engine,
        'a_ss_reference_peer': ref_peer,
        'reference_agreement': agreement,
        'rtol_engine': rtol_engine,
        'rtol_peer': rtol_peer,
        'a_ss_error_engine': abs(engine(rtol_engine)() / ref_engine - 1.0),
        'a_ss_error_peer': abs(peer(rtol_peer)() / ref_engine - 1.0),
        'wall_engine_s': t_engine,
        'wall_peer_s': t_peer,
        'rtf_engine': DURATION / t_engine,
        'rtf_peer': DURATION / t_peer,
        'speedup': t_peer / t_engine,
    }
    if args.json:
        print(json.dumps(figures))
        return 0
    print(f'paper single-stop case, {DURATION:g} s from rest, a_ss within {ACCURACY:g} '
          'of a tight-tolerance solution, one core')
    print(f'  tight references: engine a_ss = {ref_engine:.12f} m, peer {ref_peer:.12f} m '
          f'(agree to {agreement:.1e})')
    print(f'  engine rtol {rtol_engine:g}: error {figures["a_ss_error_engine"]:.1e}, '
          f'{t_engine * 1e3:.2f} ms, real-time factor {figures["rtf_engine"]:.3g} '
          '(target >= 1e5)')
    print(f'  peer   rtol {rtol_peer:g}: error {figures["a_ss_error_peer"]:.1e}, '
          f'{t_peer * 1e3:.1f} ms, real-time factor {figures["rtf_peer"]:.3g}')
    print(f'  engine / peer: {figures["speedup"]:.1f}x (target >= 50)')
    return 0


if __name__ == '__main__':
    sys.exit(main())

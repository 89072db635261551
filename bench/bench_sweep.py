"""
Wall time of the whole ``sweep`` command on the shipped Fig. 7 file, with 1 and 2 jobs.

The Fig. 7 file is 5 pendulum frequencies x 201 excitation frequencies, 300 s each
(1005 runs, plus 201 bare-structure runs for the plots). Each repeat runs the installed
program as a user does, into a fresh output folder, once with ``--jobs 1`` and once
with ``--jobs 2``, alternating, so that a neighbour's load hits both alike; the best
and the median of the repeats are reported. The numba cache is loaded once before
(the first run after a change to the engine compiles it, about 10 s, which is not
what is measured). The sweep's own final line gives the time of its run phase
(engine loaded, workers started).

The machine's own parallel efficiency is measured too (two processes spinning in pure
Python against one): on a shared 2-core machine it is often well below 2, and no
program can beat it.

    tools/bootstrap setup && .venv/bin/python bench/bench_sweep.py [--repeats N] [--json]

Targets (issue 5): whole command <= 5 s with 2 jobs; speed-up >= 1.8 from 1 to 2 jobs.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
from pathlib import Path
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, str(Path(__file__).resolve().parent))

from installed import environment, program, REPO  # noqa: E402  (the path above)

SWEEP_FILE = REPO / 'config' / 'sweeps' / 'fig7_frequency.yaml'
TARGET_WALL = 5.0
TARGET_SPEEDUP = 1.8


def run_once(jobs: int, extra: list[str]) -> tuple[float, float]:
    """
    Run the sweep once; return (wall time of the command, its run phase) [s].

    The run phase is what the sweep's final line gives: from the workers' start to the
    last run, without process start, engine load and plots.
    """
    out = Path(tempfile.mkdtemp(prefix='bench_sweep_'))
    try:
        start = time.perf_counter()
        done = subprocess.run([str(program('sweep')), str(SWEEP_FILE), '--out', str(out / 'o'),
                               '--jobs', str(jobs), *extra], env=environment(),
                              capture_output=True, text=True, check=False)
        wall = time.perf_counter() - start
        if done.returncode != 0:
            sys.exit(f'sweep failed ({done.returncode}): {done.stderr}')
        found = re.search(r'runs(?: \(\+\d+ bare\))? in ([0-9.]+) s', done.stderr)
        return wall, float(found.group(1)) if found else float('nan')
    finally:
        shutil.rmtree(out, ignore_errors=True)


def _spin(n: int) -> None:
    total = 0
    for i in range(n):
        total += i


def machine_efficiency(n: int = 10_000_000, repeats: int = 3) -> float:
    """Return the best ratio (time of one spinning process) / (two at once) [-]."""
    context = multiprocessing.get_context('fork')
    best = 0.0
    for _ in range(repeats):
        start = time.perf_counter()
        _spin(n)
        one = time.perf_counter() - start
        processes = [context.Process(target=_spin, args=(n,)) for _ in range(2)]
        start = time.perf_counter()
        for process in processes:
            process.start()
        for process in processes:
            process.join()
        two = time.perf_counter() - start
        best = max(best, 2 * one / two)
    return best


def main() -> int:
    """Run the benchmark and print its figures."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--repeats', type=int, default=5, help='repeats per job count')
    parser.add_argument('--no-plots', action='store_true', help='pass --no-plots')
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    args = parser.parse_args()
    extra = ['--no-plots'] if args.no_plots else []

    # Load (or, after an engine change, build) the numba cache and the font cache.
    run_once(2, extra)
    walls: dict[int, list[float]] = {1: [], 2: []}
    phases: dict[int, list[float]] = {1: [], 2: []}
    for _ in range(args.repeats):
        for jobs in (1, 2):
            wall, phase = run_once(jobs, extra)
            walls[jobs].append(wall)
            phases[jobs].append(phase)
    efficiency = machine_efficiency()

    report = {
        'sweep_file': str(SWEEP_FILE.relative_to(REPO)), 'repeats': args.repeats,
        'plots': not args.no_plots,
        'wall_1_job_best': min(walls[1]), 'wall_2_jobs_best': min(walls[2]),
        'wall_1_job_median': statistics.median(walls[1]),
        'wall_2_jobs_median': statistics.median(walls[2]),
        'run_phase_1_job_best': min(phases[1]), 'run_phase_2_jobs_best': min(phases[2]),
        'speedup_whole_best': min(walls[1]) / min(walls[2]),
        'speedup_whole_median': statistics.median(walls[1]) / statistics.median(walls[2]),
        'speedup_run_phase_best': min(phases[1]) / min(phases[2]),
        'machine_two_process_speedup': efficiency,
    }
    if args.json:
        print(json.dumps(report))
        return 0
    what = ('1005 runs of 300 s + 201 bare-structure runs, 7 plots' if report['plots']
            else '1005 runs of 300 s, --no-plots')
    print(f'sweep {report["sweep_file"]} ({what}), {args.repeats} repeats')
    print(f'  whole command, 1 job:   best {report["wall_1_job_best"]:.2f} s, '
          f'median {report["wall_1_job_median"]:.2f} s')
    print(f'  whole command, 2 jobs:  best {report["wall_2_jobs_best"]:.2f} s, '
          f'median {report["wall_2_jobs_median"]:.2f} s   (target <= {TARGET_WALL:g} s)')
    print(f'  speed-up 1 -> 2 jobs:   whole command {report["speedup_whole_best"]:.2f} '
          f'(best) {report["speedup_whole_median"]:.2f} (median); run phase '
          f'{report["speedup_run_phase_best"]:.2f}   (target >= {TARGET_SPEEDUP:g})')
    print(f'  this machine: 2 spinning processes do {efficiency:.2f} times the work of '
          'one (the ceiling for any speed-up)')
    return 0


if __name__ == '__main__':
    sys.exit(main())

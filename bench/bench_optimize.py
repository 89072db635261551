"""
Wall time of ``optimize`` on the shipped study, and its rate against the sweep's own.

The study (config/designs/paper_single_speed_limit.yaml) is 2 design variables, 21 load
cases of 300 s and a budget of 2000 designs: 66 generations of 30, 41580 runs. It is run
as a user runs it, the installed program with ``--jobs 2`` into a fresh folder; its final
line gives the search phase (runs computed, seconds, runs/s). In the same invocation
the installed ``sweep`` runs the same work: designs taken evenly from the optimizer's own
history, each over the 21 load cases, as a sweep file of ``sets`` times ``vary``, with
``--jobs 2 --no-plots``; its final line gives its rate. The ratio of the two rates says
what the optimizer's machinery (the generation barrier of differential evolution, the
cache, the reductions) costs against a plain sweep of the same runs. The machine load
(``uptime``) is printed before and after: on a shared 2-core machine it decides the
figures more than anything else.

    tools/bootstrap setup && .venv/bin/python bench/bench_optimize.py [--sweep-designs N]

Target (issue 13): the whole study <= 60 s on 2 cores.
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path
import re
import resource
import shutil
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, str(Path(__file__).resolve().parent))

import installed  # noqa: E402  (the path above)
from installed import program, REPO, uptime  # noqa: E402

STUDY = REPO / 'config' / 'designs' / 'paper_single_speed_limit.yaml'
BASE = REPO / 'config' / 'paper_single.yaml'
TARGET_WALL = 60.0
RATE = re.compile(r'(\d+) runs(?: \(\+\d+ bare\))? in ([0-9.]+) s')


def environment() -> dict[str, str]:
    """Return the installed programs' environment, with the numba cache of env.sh."""
    env = installed.environment()
    env.setdefault('NUMBA_CACHE_DIR', str(REPO / 'build' / 'numba-cache'))
    return env


def cpu_time() -> float:
    """Return the CPU time [s] of the finished child processes and theirs, so far."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def run(name: str, *args: str | Path) -> tuple[float, float, int, float, str]:
    """
    Run an installed program; return (wall, CPU time, runs, their time [s], stderr).

    The CPU time includes the program's worker processes. On a loaded machine it is the
    steadier figure: half of it is what the command would take on two idle cores.
    """
    cpu = cpu_time()
    start = time.perf_counter()
    done = subprocess.run([str(program(name)), *map(str, args)], env=environment(),
                          capture_output=True, text=True, check=False)
    wall = time.perf_counter() - start
    cpu = cpu_time() - cpu
    if done.returncode != 0:
        sys.exit(f'{name} failed ({done.returncode}): {done.stderr}')
    found = RATE.search(done.stderr)
    if found is None:
        sys.exit(f'{name}: no "N runs in T s" in its output: {done.stderr}')
    return wall, cpu, int(found.group(1)), float(found.group(2)), done.stderr.strip()


def sweep_file(folder: Path, history: Path, designs: int) -> Path:
    """Write a sweep of ``designs`` designs of ``history`` over the load cases."""
    with open(history, newline='') as f:
        rows = list(csv.DictReader(f))
    # Evenly through the history: early designs spread over the box, late ones gather
    # near the optimum, and runs of different designs cost differently.
    rows = rows[::max(1, len(rows) // designs)][:designs]
    sets = [{'absorber.pendulum_frequency': float(r['absorber.pendulum_frequency']),
             'absorber.mass_ratio': float(r['absorber.mass_ratio'])} for r in rows]
    document = {'base': str(BASE), 'duration': 300, 'steady_periods': 20,
                'vary': {'excitation.frequency': {'start': 1.3, 'stop': 1.7, 'num': 21}},
                'sets': sets}
    path = folder / 'same_runs.yaml'
    # JSON is YAML: the sweep reads it as written.
    path.write_text(json.dumps(document), encoding='utf-8')
    return path


def main() -> int:
    """Run the benchmark and print its figures."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--sweep-designs', type=int, default=200,
                        help='designs of the history the sweep runs (x 21 load cases)')
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    args = parser.parse_args()
    folder = Path(tempfile.mkdtemp(prefix='bench_optimize_'))
    try:
        load_before = uptime()
        # Load the numba cache (the first run after an engine change compiles it).
        subprocess.run([str(program('simulate')), str(BASE), '--duration', '1'],
                       env=environment(), capture_output=True, check=True)
        wall, cpu, runs, phase, line = run('optimize', STUDY, '--out', folder / 'study',
                                           '--jobs', '2')
        same = sweep_file(folder, folder / 'study' / 'history.csv', args.sweep_designs)
        sweep_wall, sweep_cpu, sweep_runs, sweep_phase, _ = run(
            'sweep', same, '--out', folder / 'sweep', '--jobs', '2', '--no-plots')
        load_after = uptime()
        result = json.loads((folder / 'study' / 'result.json').read_text())
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    rate = runs / phase
    sweep_rate = sweep_runs / sweep_phase
    report = {
        'study': str(STUDY.relative_to(REPO)), 'wall': wall, 'cpu': cpu, 'runs': runs,
        'cpu_per_run': cpu / runs, 'sweep_cpu_per_run': sweep_cpu / sweep_runs,
        'search_phase': phase, 'rate': rate, 'designs_per_s': runs / 21 / phase,
        'sweep_runs': sweep_runs, 'sweep_phase': sweep_phase, 'sweep_wall': sweep_wall,
        'sweep_rate': sweep_rate, 'rate_over_sweep': rate / sweep_rate,
        'target_wall': TARGET_WALL, 'uptime_before': load_before, 'uptime_after': load_after,
        'objective': result['objective'], 'feasible': result['feasible'],
    }
    if args.json:
        print(json.dumps(report))
        return 0
    print(f'optimize {report["study"]} --jobs 2 ({runs} runs)')
    print(f'  whole command:  {wall:.1f} s (target <= {TARGET_WALL:.0f} s: '
          f'{"met" if wall <= TARGET_WALL else "NOT met"})')
    print(f'  search phase:   {phase:.1f} s, {rate:.0f} runs/s, '
          f'{report["designs_per_s"]:.1f} designs/s')
    print(f'  CPU time:       {cpu:.1f} s ({1e3 * cpu / runs:.2f} ms per run; on two idle '
          f'cores the command would take about {cpu / 2:.0f} s)')
    print(f'  sweep of {args.sweep_designs} of its designs x 21 load cases '
          f'({sweep_runs} runs, --jobs 2): {sweep_rate:.0f} runs/s')
    print(f'  optimize / sweep rate: {rate / sweep_rate:.2f}; CPU per run: '
          f'{1e3 * report["sweep_cpu_per_run"]:.2f} ms in the sweep, '
          f'ratio {report["cpu_per_run"] / report["sweep_cpu_per_run"]:.2f}')
    print(f'  answer: {line.split(": ", 1)[1].split(";")[0]}')
    print(f'  load before: {load_before}')
    print(f'  load after:  {load_after}')
    return 0


if __name__ == '__main__':
    sys.exit(main())

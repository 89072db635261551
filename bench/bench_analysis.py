"""
Speed of ``analyze``: orbit, continuation and basin map, against plain simulator runs.

Each figure is the wall time of the analysis and its ratio to plain ``Simulator.run``
calls covering the same simulated time, measured in the same process just before (so
the machine's load at the time weighs on both; ``uptime`` is printed before and after).
Process start and numba's cache load are excluded by a warm-up.

    .venv/bin/python bench/bench_analysis.py [--quick] [--json]

Targets (issue 12): orbit on the paper's single-stop case <= 50 ms; a continuation up
and down over 201 points with 200 settle periods <= 3 s on 2 cores; a 64 x 64 basin map
of 200-period runs <= 15 s on 2 cores.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import subprocess
import sys
import time
from typing import Any, Callable

import numpy as np
from pendimpact_ros.analysis import attractors as att
from pendimpact_ros.analysis.continuation import continuation
from pendimpact_ros.analysis.orbit import find_orbit
from pendimpact_ros.core.params import load, Params
from pendimpact_ros.core.simulator import Simulator
from pendimpact_ros.sweep import backends

CONFIG = Path(__file__).resolve().parents[1] / 'config'
SETTLE = 200


def uptime() -> str:
    """Return the output of ``uptime`` (the machine's load)."""
    done = subprocess.run(['uptime'], capture_output=True, text=True, check=False)
    return done.stdout.strip()


def best(run: Callable[[], Any], repeats: int) -> float:
    """Return the shortest wall time of ``repeats`` calls [s]."""
    shortest = float('inf')
    for _ in range(repeats):
        start = time.perf_counter()
        run()
        shortest = min(shortest, time.perf_counter() - start)
    return shortest


def cpu() -> float:
    """Return the CPU time of this process and its finished children [s]."""
    times = os.times()
    return times.user + times.system + times.children_user + times.children_system


def plain_runs(params: Params, states: list[list[float]],
               periods: int) -> tuple[float, float]:
    """Return the wall and CPU time of a plain run of ``periods`` from each state [s]."""
    duration = periods * params.excitation_period
    start, start_cpu = time.perf_counter(), cpu()
    for state in states:
        Simulator(params.with_overrides({'initial.state': state})).run(duration)
    return time.perf_counter() - start, cpu() - start_cpu


def bench_orbit(repeats: int) -> dict[str, float]:
    """Time ``analyze orbit`` on the paper's single-stop case."""
    params = load(CONFIG / 'paper_single.yaml')
    find_orbit(params)
    t_orbit = best(lambda: find_orbit(params), repeats)
    t_plain = best(lambda: Simulator(params).run(SETTLE * params.excitation_period),
                   repeats)
    return {'orbit_s': t_orbit, 'plain_200_periods_s': t_plain, 'ratio': t_orbit / t_plain}


def bench_continuation(points: int) -> dict[str, float]:
    """Time a continuation up and down of the classical absorber over Omega."""
    params = load(CONFIG / 'paper_classical.yaml')
    values = np.linspace(0.8, 2.4, points)
    start, start_cpu = time.perf_counter(), cpu()
    found = continuation(params, 'excitation.frequency', values, direction='both',
                         settle_periods=SETTLE)
    t_cont, cpu_cont = time.perf_counter() - start, cpu() - start_cpu
    t_plain = cpu_plain = 0.0
    for p in found:
        point = params.with_overrides({'excitation.frequency': p.value})
        wall, used = plain_runs(point, [list(point['initial.state'])], SETTLE)
        t_plain += wall
        cpu_plain += used
    return {'points': float(len(found)), 'continuation_s': t_cont, 'plain_runs_s': t_plain,
            'ratio': t_cont / t_plain, 'cpu_continuation_s': cpu_cont,
            'cpu_ratio': cpu_cont / cpu_plain}


def bench_basins(size: int, jobs: int) -> dict[str, float]:
    """Time a basin map of the classical absorber at Omega = 1.2 on ``jobs`` cores."""
    params = load(CONFIG / 'paper_classical.yaml', ['excitation.frequency=1.2'])
    grid = att.default_grid(params, size)
    att.warm_up(params)
    start, start_cpu = time.perf_counter(), cpu()
    with backends.open_executor(jobs=jobs) as pool:
        basins = att.find_attractors(params, grid, settle_periods=SETTLE, executor=pool)
    t_basin, cpu_basin = time.perf_counter() - start, cpu() - start_cpu
    # Plain runs from every 8th grid state, scaled to the grid and shared over the cores.
    states = [list(s) for s in grid.states().reshape(-1, 4)[::8]]
    wall, cpu_plain = plain_runs(params, states, SETTLE)
    scale = size * size / len(states)
    t_plain = wall * scale / jobs
    periods = sum(e.periods for e in basins.endings)
    # On a busy machine the workers wait for a core: CPU time says what the work costs.
    return {'runs': float(size * size), 'jobs': float(jobs), 'basins_s': t_basin,
            'plain_runs_s_per_core': t_plain, 'ratio': t_basin / t_plain,
            'cpu_basins_s': cpu_basin, 'cpu_plain_s': cpu_plain * scale,
            'cpu_ratio': cpu_basin / (cpu_plain * scale),
            'periods_per_run': periods / (size * size),
            'attractors': float(len(basins.attractors))}


def main() -> int:
    """Measure and print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--quick', action='store_true',
                        help='smaller problems (51 points, 16 x 16), for a try')
    parser.add_argument('--jobs', type=int, default=2, help='cores for the basin map')
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    args = parser.parse_args()
    load_before = uptime()
    find_orbit(load(CONFIG / 'paper_single.yaml'))          # warm-up: numba's cache load
    figures = {
        'orbit': bench_orbit(5 if args.quick else 20),
        'continuation': bench_continuation(51 if args.quick else 201),
        'basins': bench_basins(16 if args.quick else 64, args.jobs),
        'uptime_before': load_before,
        'uptime_after': uptime(),
    }
    if args.json:
        print(json.dumps(figures))
        return 0
    o, c, b = figures['orbit'], figures['continuation'], figures['basins']
    print(f'load before: {figures["uptime_before"]}')
    print(f'orbit, paper single stop: {o["orbit_s"] * 1e3:.1f} ms (target <= 50 ms), '
          f'{o["ratio"]:.2f} x a plain {SETTLE}-period run ({o["plain_200_periods_s"] * 1e3:.1f}'
          ' ms)')
    print(f'continuation, classical, {c["points"]:.0f} points up and down x {SETTLE} '
          f'periods: {c["continuation_s"]:.2f} s (target <= 3 s), {c["ratio"]:.2f} x the '
          f'plain runs ({c["plain_runs_s"]:.2f} s); CPU time {c["cpu_continuation_s"]:.2f} s, '
          f'{c["cpu_ratio"]:.2f} x the plain runs (one core: a branch is sequential)')
    print(f'basins, classical at Omega = 1.2, {b["runs"]:.0f} runs x {SETTLE}+ periods on '
          f'{b["jobs"]:.0f} cores: {b["basins_s"]:.2f} s (target <= 15 s), {b["ratio"]:.2f} x'
          f' the plain runs shared over the cores ({b["plain_runs_s_per_core"]:.2f} s); '
          f'{b["periods_per_run"]:.0f} periods per run, {b["attractors"]:.0f} attractors; '
          f'CPU time {b["cpu_basins_s"]:.2f} s, {b["cpu_ratio"]:.2f} x the plain runs')
    print(f'load after: {figures["uptime_after"]}')
    return 0


if __name__ == '__main__':
    sys.exit(main())

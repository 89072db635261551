"""
Cost of compliant contact against rigid stops, on the paper's cases, in one run.

The headline: the paper's single-stop case (config/paper_single.yaml, 300 s from rest)
with Hunt-Crossley contact at a steel-like stiffness (1.5e10 N/m^1.5: a 40 g steel ball
on a steel bar, docs/contact.md) against the same case with rigid stops, both at the
default tolerance, timed in this process after a warm-up (numba's cache load excluded),
best of several repeats. Then the same ratio over a scan of stiffness for both compliant
models, the three absorbers and a double stop whose pendulum rattles between close
stops (alpha = 0.01 rad), with the contact time against the excitation period, to
show where the issue's target (no more than 10 times the rigid run where a contact lasts
at least 1e-4 of the period) holds and where it stops holding.

Wall time on a shared machine counts the time the process waits for a core; CPU time
(``time.process_time``) does not. Both are printed, with the load average before and
after (``uptime``).

    .venv/bin/python bench/bench_contact.py [--repeats N] [--json] [--no-scan]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from typing import Any

from pendimpact_ros.core.params import Params
from pendimpact_ros.core.simulator import RunResult, Simulator

DURATION = 300.0
STEEL = 1.5e10
# The paper's three cases, and a double stop with close stops, where the pendulum rattles.
CASES: dict[str, tuple[str, dict[str, Any]]] = {
    'single': ('config/paper_single.yaml', {}),
    'double': ('config/paper_double.yaml', {}),
    'classical': ('config/paper_classical.yaml', {}),
    'rattle': ('config/paper_double.yaml', {'absorber.clearance_angle': 0.01}),
}
SCAN_HUNT_CROSSLEY = (1e4, 1e6, 1e8, 1e10, 1e12, 1e14)
SCAN_KELVIN_VOIGT = (1e3, 1e5, 1e7, 1e9, 1e11, 1e13)


def timed(params: Params, repeats: int) -> tuple[float, float, RunResult]:
    """Return the best wall and CPU times [s] of ``repeats`` 300 s runs, and a result."""
    best_wall = best_cpu = math.inf
    result = None
    for _ in range(repeats):
        wall0 = time.perf_counter()
        cpu0 = time.process_time()
        result = Simulator(params).run(DURATION)
        best_cpu = min(best_cpu, time.process_time() - cpu0)
        best_wall = min(best_wall, time.perf_counter() - wall0)
    assert result is not None
    return best_wall, best_cpu, result


def case_params(case: str) -> Params:
    """Return the parameters of one of CASES, with rigid stops."""
    path, overrides = CASES[case]
    return Params.from_yaml(path).with_overrides(overrides)


def uptime() -> str:
    """Return what ``uptime`` prints (the load average), or the load from os."""
    try:
        done = subprocess.run(['uptime'], capture_output=True, text=True, check=True)
        return done.stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return 'load average: ' + ', '.join(f'{v:.2f}' for v in os.getloadavg())


def compare(case: str, contact: str, stiffness: float, rigid: tuple[float, float, RunResult],
            repeats: int) -> dict[str, Any]:
    """Time one compliant run against the rigid one measured before it."""
    params = case_params(case).with_overrides(
        {'model.contact': contact, 'contact.stiffness': stiffness})
    wall, cpu, result = timed(params, repeats)
    period = params.excitation_period
    return {
        'case': case, 'contact': contact, 'stiffness': stiffness,
        'contact_duration_min': result.metrics.contact_duration_min,
        'contacts_per_period': result.impacts * period / DURATION,
        'duration_per_period': result.metrics.contact_duration_min / period,
        'wall_s': wall, 'cpu_s': cpu, 'wall_ratio': wall / rigid[0], 'cpu_ratio': cpu / rigid[1],
        'real_time_factor': DURATION / wall, 'steps': result.steps,
        'rejected_steps': result.rejected_steps, 'rigid_steps': rigid[2].steps,
        'impacts': result.impacts, 'a_ss': result.metrics.a_ss,
        'a_ss_rigid': rigid[2].metrics.a_ss,
    }


def main() -> int:
    """Measure and print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--repeats', type=int, default=15, help='timed runs of each case')
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    parser.add_argument('--no-scan', action='store_true', help='the headline only')
    args = parser.parse_args()
    if hasattr(os, 'sched_setaffinity'):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    load_before = uptime()
    for contact in ('hunt_crossley', 'kelvin_voigt', 'rigid'):     # warm-up: cache loads
        Simulator(Params({'model.contact': contact})).run(10.0)
    rigid = {case: timed(case_params(case), args.repeats) for case in CASES}
    headline = compare('single', 'hunt_crossley', STEEL, rigid['single'], args.repeats)
    rows = []
    if not args.no_scan:
        for case in CASES:
            for contact, scan in (('hunt_crossley', SCAN_HUNT_CROSSLEY),
                                  ('kelvin_voigt', SCAN_KELVIN_VOIGT)):
                rows += [compare(case, contact, k, rigid[case], args.repeats) for k in scan]
    load_after = uptime()
    rigid_single = rigid['single']
    figures = {'uptime_before': load_before, 'uptime_after': load_after,
               'rigid_wall_s': rigid_single[0], 'rigid_cpu_s': rigid_single[1],
               'rigid_real_time_factor': DURATION / rigid_single[0],
               'headline': headline, 'scan': rows}
    if args.json:
        print(json.dumps(figures))
        return 0
    print(f'uptime before: {load_before}')
    print(f'paper single-stop case, {DURATION:g} s from rest, default tolerance, one core, '
          f'best of {args.repeats}')
    print(f'  rigid:                       wall {rigid_single[0] * 1e3:7.2f} ms, '
          f'cpu {rigid_single[1] * 1e3:7.2f} ms, real-time factor '
          f'{DURATION / rigid_single[0]:.3g}, {rigid_single[2].steps} steps')
    print(f'  hunt_crossley k = {STEEL:.2g} N/m^1.5: wall {headline["wall_s"] * 1e3:7.2f} ms, '
          f'cpu {headline["cpu_s"] * 1e3:7.2f} ms, real-time factor '
          f'{headline["real_time_factor"]:.3g}, {headline["steps"]} steps')
    print(f'  ratio to rigid: wall {headline["wall_ratio"]:.1f}x, cpu {headline["cpu_ratio"]:.1f}x'
          f' (target <= 10x); shortest contact {headline["contact_duration_min"]:.2e} s = '
          f'{headline["duration_per_period"]:.1e} of the period')
    if rows:
        print('case       contact        k [N/m^n]  contact/period  contacts/period  '
              'steps (rigid)  cpu ratio  wall ratio')
        for row in rows:
            print(f'{row["case"]:10s} {row["contact"]:13s} {row["stiffness"]:10.0e}  '
                  f'{row["duration_per_period"]:14.1e}  {row["contacts_per_period"]:15.1f}  '
                  f'{row["steps"]:6d} ({row["rigid_steps"]:5d})  {row["cpu_ratio"]:9.1f}  '
                  f'{row["wall_ratio"]:10.1f}')
    print(f'uptime after: {load_after}')
    return 0


if __name__ == '__main__':
    sys.exit(main())

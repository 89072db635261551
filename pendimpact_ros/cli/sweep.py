"""
``sweep``: run a sweep file's parameter sets, tabulate and plot the metrics.

Example: ``sweep config/sweeps/fig7_frequency.yaml --out out/fig7``
"""

from __future__ import annotations

import argparse
import importlib
from pathlib import Path
import signal
import sys
import threading
from types import FrameType
from typing import Sequence

from pendimpact_ros.cli import common as cli
from pendimpact_ros.cli import extras
from pendimpact_ros.core.errors import ConfigError
from pendimpact_ros.sweep.backends import Backend, DaskBackend, default_jobs, ForkBackend
from pendimpact_ros.sweep.bare import bare_runs
from pendimpact_ros.sweep.execution import execute
from pendimpact_ros.sweep.results import RESULTS_FILE
from pendimpact_ros.sweep.schema import load_sweep, Sweep

DESCRIPTION = """\
Run every parameter set of a sweep file (docs/sweeps.md) and write DIR/results.csv:
one row per run with the varied parameters, the metrics of `simulate` and a status
(ok, or the error of a run that failed; the sweep goes on). Rows are appended as runs
finish; run the same command again to resume an interrupted sweep. Beside the table go
one PNG per metric against the first varied parameter, one curve per value of the
others, with the bare structure (no absorber) for comparison. A file with
`continuation: up|down|both` steps its one parameter as `analyze continuation` does,
each point from where the last ended, and writes DIR/continuation.csv and its plots.

  offline, in parallel:   sweep FILE --out DIR [--jobs N]
  on a Dask cluster:      sweep FILE --out DIR --executor dask --scheduler tcp://HOST:8786
  into a running node:    sweep FILE --out DIR --live [--node /pendimpact_sim]

exit codes: 0 ok (failed runs are rows of the table, not errors), 2 invalid input
(nothing ran), 1 the sweep could not go on, 130 interrupted (what was done is kept)"""


def build_parser(prog: str) -> cli.ArgumentParser:
    """Return the argument parser of ``sweep``."""
    parser = cli.ArgumentParser(prog=prog, description=DESCRIPTION)
    parser.add_argument('file', metavar='FILE', help='sweep file (YAML), e.g. '
                        'config/sweeps/fig7_frequency.yaml')
    parser.add_argument('--out', required=True, type=Path, metavar='DIR',
                        help='output folder: results.csv, bare.csv, sweep.json, *.png; '
                             'an existing one of the same sweep is resumed')
    parser.add_argument('--jobs', '-j', type=int, default=None, metavar='N',
                        help='worker processes for offline runs (default: all cores, '
                             f'{default_jobs()} here)')
    parser.add_argument('--executor', choices=('local', 'dask'), default='local',
                        help='where offline runs go: local processes (default) or a Dask '
                             'distributed cluster (--scheduler)')
    parser.add_argument('--scheduler', metavar='ADDRESS',
                        help='address of the Dask scheduler, e.g. tcp://127.0.0.1:8786 (the '
                             'scheduler, like the workers, must be able to import '
                             'pendimpact_ros)')
    parser.add_argument('--connect-timeout', type=float, default=10.0, metavar='S',
                        help='seconds to wait for the Dask scheduler (default: %(default)s)')
    parser.add_argument('--live', action='store_true',
                        help='apply each set to a running sim node (parameter services, '
                             '~/reset) and take the metrics from its topics')
    parser.add_argument('--node', default='/pendimpact_sim', metavar='NAME',
                        help='the node --live drives (default: %(default)s)')
    parser.add_argument('--live-timeout', type=float, default=60.0, metavar='S',
                        help='--live: wall seconds to wait for the node, and per run '
                             "beyond its duration at the node's real-time factor "
                             '(default: %(default)s)')
    parser.add_argument('--live-real-time-factor', type=float, default=None, metavar='R',
                        help='--live: run the node at sim.real_time_factor R during the '
                             'sweep and put its own back after. A node at 0 (as fast as '
                             'possible), or faster than this machine lets the sweep read, '
                             'loses samples: such a run is marked incomplete, and not '
                             'plotted; lower R then')
    parser.add_argument('--no-plots', action='store_true',
                        help='write the table only (no PNGs, no bare-structure runs)')
    parser.add_argument('--check', action='store_true',
                        help='validate FILE, say what would run, and stop')
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``sweep`` / ``pendimpact-sweep``."""
    prog = cli.program_name('sweep')
    parser = build_parser(prog)
    args = parser.parse_args(argv)
    if args.scheduler and args.executor != 'dask':
        parser.error('--scheduler goes with --executor dask')
    if args.executor == 'dask' and not args.scheduler:
        parser.error('--executor dask needs --scheduler ADDRESS')
    if args.jobs is not None and (args.executor == 'dask' or args.live):
        parser.error('--jobs is for local offline runs (a Dask cluster has its own '
                     'workers; --live drives one node)')
    if args.live_real_time_factor is not None and not args.live:
        parser.error('--live-real-time-factor goes with --live')
    if args.live and args.executor == 'dask':
        parser.error('--live and --executor dask exclude each other')
    if args.jobs is not None and args.jobs < 1:
        parser.error(f'--jobs {args.jobs}: allowed is an integer >= 1')
    return cli.run_main(prog, lambda: _sweep(prog, args))


def _interrupt(signum: int, frame: FrameType | None) -> None:
    # SIGTERM (a batch system, `kill`) stops the sweep like Ctrl-C: rows kept.
    raise KeyboardInterrupt


def _sweep(prog: str, args: argparse.Namespace) -> int:
    sweep = load_sweep(args.file)
    extras.require_for_sweep(list(sweep.outputs), plots=not args.no_plots,
                             live=args.live, dask=args.executor == 'dask')
    if args.check:
        print(describe(sweep))
        return cli.EXIT_OK
    if sweep.continuation:
        return _continuation(prog, sweep, args)
    signal.signal(signal.SIGTERM, _interrupt)
    backend: Backend
    mode = 'offline'
    if args.live:
        # Imported only here: rclpy is not needed for offline sweeps.
        sweep_live = importlib.import_module('pendimpact_ros.sweep.live')
        if sweep.outputs:
            raise ConfigError(f'{sweep.path}: {", ".join(sweep.outputs)}: per-run outputs '
                              'are for offline sweeps; with --live, record on the node '
                              '(record.path) instead')
        sweep_live.check_sweep(sweep)
        backend = sweep_live.LiveBackend(args.node, sweep=sweep, timeout=args.live_timeout,
                                         real_time_factor=args.live_real_time_factor)
        # Connect and check the node now: a refusal must come before anything is written.
        try:
            backend.start()
        except BaseException:
            backend.close()
            raise
        mode = 'live'
        what = f'live on {args.node}'
    elif args.executor == 'dask':
        backend = DaskBackend(args.scheduler, timeout=args.connect_timeout)
        what = f'on the Dask cluster at {args.scheduler} ({backend.slots} threads)'
    else:
        jobs = args.jobs if args.jobs is not None else default_jobs()
        jobs = max(1, min(jobs, len(sweep) + len(bare_runs(sweep))))
        # Worker processes even for one job: a run that crashes the process is then a
        # failed row, as with more jobs, and this process imports the plots meanwhile.
        backend = ForkBackend(jobs)
        what = f'{jobs} job{"s" if jobs > 1 else ""}'
    importer = _Importer('pendimpact_ros.sweep.plots')
    forked = isinstance(backend, ForkBackend)
    summary = execute(sweep, args.out, backend, bare=not args.no_plots, mode=mode,
                      preload=forked,
                      on_start=importer.start if forked and not args.no_plots else None)
    results = args.out / RESULTS_FILE
    failed = f', {summary.failed} failed' if summary.failed else ''
    before = f' ({summary.resumed} done before)' if summary.resumed else ''
    if not summary.complete:
        done = summary.resumed + summary.ran
        print(f'{prog}: interrupted after {done} of {summary.runs} runs{failed}; they are in '
              f'{results}: run the same command again to resume', file=sys.stderr)
        return cli.EXIT_INTERRUPTED
    total = summary.ran + summary.bare_ran
    rate = total / summary.wall_time if summary.wall_time > 0 else 0.0
    bare = f' (+{summary.bare_ran} bare)' if summary.bare_ran else ''
    line = (f'{prog}: {summary.ran} runs{bare} in {summary.wall_time:.2f} s ({rate:.3g} '
            f'runs/s, {what}, started in {summary.startup_time:.2f} s){before}{failed}; '
            f'table {results}')
    if not args.no_plots:
        # matplotlib is imported only when plotting.
        importer.join()
        from pendimpact_ros.sweep import plots as sweep_plots
        written = sweep_plots.plot_sweep(sweep, args.out,
                                         jobs=backend.slots if forked else 1)
        line += f', {len(written)} plots in {args.out}'
    print(line, file=sys.stderr)
    return cli.EXIT_OK


def _continuation(prog: str, sweep: Sweep, args: argparse.Namespace) -> int:
    # The points of a branch start from each other: one after the other, here.
    if args.live or args.executor == 'dask' or args.jobs is not None:
        raise ConfigError(f'{sweep.path}: continuation: its points run one after the other '
                          'in this process: --live, --executor dask and --jobs do not apply')
    extras.require('continuation:', 'analysis', ('scipy',))
    from pendimpact_ros.sweep.continuation import run_continuation

    points = run_continuation(sweep, args.out, plots=not args.no_plots)
    jumps = sum(p.jump for p in points)
    failed = sum(p.status != 'ok' for p in points)
    plots = '' if args.no_plots else f', 3 plots in {args.out}'
    print(f'{prog}: continuation {sweep.continuation} over {len(sweep)} values of '
          f'{sweep.columns[0]}: {len(points)} points, {jumps} jump{"s" * (jumps != 1)}'
          + (f', {failed} failed' if failed else '')
          + f'; table {args.out / "continuation.csv"}{plots}', file=sys.stderr)
    return cli.EXIT_OK


class _Importer:
    """
    Import a module in a background thread.

    The workers run the sweep meanwhile, and this process only waits for their
    results: matplotlib (about 0.4 s to import) is then ready when the plots are due.
    """

    def __init__(self, module: str) -> None:
        self.module = module
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        # Started only after the workers are forked: forking a process with threads is
        # unsafe.
        self._thread = threading.Thread(target=self._import, daemon=True)
        self._thread.start()

    def _import(self) -> None:
        try:
            importlib.import_module(self.module)
        except Exception:  # noqa: B902 - the import in the main thread reports it
            pass

    def join(self) -> None:
        if self._thread is not None:
            self._thread.join()
            self._thread = None


def describe(sweep: Sweep) -> str:
    """Say in a few lines what a sweep would run (for ``--check``)."""
    if sweep.continuation:
        points = len(sweep) * (2 if sweep.continuation == 'both' else 1)
        lines = [f'{sweep.path}: {points} runs of {sweep.settle_periods} periods, a '
                 f'continuation {sweep.continuation}: each point from where the last one '
                 f'ended (steady window: the last {sweep.steady_periods} periods)']
    else:
        lines = [f'{sweep.path}: {len(sweep)} runs of {sweep.duration:g} s '
                 f'(steady window: the last {sweep.steady_periods} periods)']
    if sweep.base is not None:
        lines.append(f'  base: {sweep.base}')
    for index, name in enumerate(sweep.columns):
        values = list(dict.fromkeys(run.key[index] for run in sweep.runs))
        shown = ', '.join(values[:3]) + (f', ... {values[-1]}' if len(values) > 4 else
                                         ''.join(f', {v}' for v in values[3:]))
        lines.append(f'  {name}: {len(values)} values: {shown}')
    bare = bare_runs(sweep) if not sweep.continuation else ()
    if bare:
        lines.append(f'  and {len(bare)} bare-structure run{"s" if len(bare) > 1 else ""} '
                     'for the plots')
    for key, pattern in sweep.outputs.items():
        lines.append(f'  {key}: {pattern} per run')
    return '\n'.join(lines)


if __name__ == '__main__':
    sys.exit(main())

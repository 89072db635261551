"""
``simulate``: one offline run of the absorber, metrics as a table or JSON.

Example: ``simulate config/paper_single.yaml --set absorber.restitution=0.8 --json``

``--record RUN.mcap`` and ``--rerun RUN.rrd`` write the run as the node would: the same
MCAP log (:mod:`pendimpact_ros.recording.recorder`) and the same Rerun views
(:mod:`pendimpact_ros.viz.visualiser`), with samples at ``--sample-rate``.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
import sys
from typing import Any, Sequence

from pendimpact_ros.cli import common as cli
from pendimpact_ros.cli import extras
from pendimpact_ros.core.errors import ConfigError, IntegrationError
from pendimpact_ros.core.metrics import METRIC_DESCRIPTIONS, METRIC_NAMES, METRIC_UNITS
from pendimpact_ros.core.params import load, Params
from pendimpact_ros.core.records import Output
from pendimpact_ros.core.simulator import Simulator

DESCRIPTION = """\
Simulate the impact vibration absorber offline from its initial state and print the
metrics of the run:

""" + '\n'.join(f'  {name:24s} [{METRIC_UNITS[name]}] {METRIC_DESCRIPTIONS[name]}'
                for name in METRIC_NAMES) + """

Parameters come from CONFIG (a ROS 2 parameter file such as config/paper_single.yaml,
the same the node reads) and --set overrides; without CONFIG the built-in defaults
are the paper's single-stop case. --record and --rerun write the motion sampled at
--sample-rate as the node's MCAP log and as Rerun views (open them with `review` and
`rerun`); --sections draws the run's Poincare sections (needs matplotlib).

The steady window is the last --steady-periods excitation periods of the run; one
longer than the run is refused, and a run shorter than the default window is taken
whole (said on stderr: a_ss then includes the transient).

exit codes: 0 ok, 1 the integration failed (what was simulated before it is still
written to --record and --rerun), 2 invalid input, an output file that exists or a
missing extra (nothing ran)"""


#: The steady window when --steady-periods is not given [excitation periods].
STEADY_PERIODS = 20


def build_parser(prog: str) -> cli.ArgumentParser:
    """Return the argument parser of ``simulate``."""
    parser = cli.ArgumentParser(prog=prog, description=DESCRIPTION)
    cli.add_parameter_arguments(parser)
    parser.add_argument('--duration', type=float, default=300.0, metavar='T',
                        help='simulated time [s] (default: %(default)s)')
    parser.add_argument('--steady-periods', type=int, default=None, metavar='N',
                        help='excitation periods at the end over which a_ss and '
                             f'impacts_per_period are taken (default: {STEADY_PERIODS}, '
                             'or the whole run if it is shorter)')
    parser.add_argument('--json', action='store_true',
                        help='print one JSON object (metrics and run facts) instead of a table')
    parser.add_argument('--record', metavar='FILE.mcap',
                        help='write the run to an MCAP log, as the node records it (split '
                             'into FILE_0.mcap, FILE_1.mcap, ... by --set '
                             'record.max_size=BYTES or record.max_duration=SECONDS)')
    parser.add_argument('--overwrite', action='store_true',
                        help='let --record, --rerun and --sections replace existing files')
    parser.add_argument('--rerun', metavar='FILE.rrd',
                        help='write the Rerun views of the run to an .rrd file')
    parser.add_argument('--sections', metavar='FILE.png',
                        help='draw the Poincare sections of the run: the impact map '
                             '(excitation phase against impact speed) and the stroboscopic '
                             'section (x, dx/dt at phase 0), coloured by time')
    parser.add_argument('--sample-rate', type=float, default=100.0, metavar='HZ',
                        help='samples per simulated second for --record and --rerun '
                             '(default: %(default)s)')
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``simulate`` / ``pendimpact-simulate``."""
    prog = cli.program_name('simulate')
    args = build_parser(prog).parse_args(argv)
    return cli.run_main(prog, lambda: _simulate(args))


def _simulate(args: argparse.Namespace) -> int:
    _require_extras(args)
    params = load(args.config, args.overrides)
    if not (math.isfinite(args.duration) and args.duration > 0):
        raise ConfigError(f'--duration {args.duration!r} is invalid: allowed is a finite '
                          'number > 0 [s]')
    steady_periods, note = _steady_periods(args, params)
    sections = _sections_path(args)
    outputs = _Outputs(args, params)
    try:
        simulator = Simulator(params, sample_rate=outputs.sample_rate)
        try:
            result = simulator.run(args.duration, steady_periods=steady_periods)
        except IntegrationError as exc:
            # Keep what was simulated before the failure: it shows how it came about.
            outputs.write(exc.output)
            raise
        outputs.write(result.output)
    finally:
        outputs.close()
    if sections is not None:
        _draw_sections(sections, params, args.duration)
    report: dict[str, object] = dict(result.metrics.to_dict())
    report.update(status='ok', duration=args.duration, steady_periods=steady_periods,
                  steady_window_periods=result.extrema.window_periods,
                  impacts=result.impacts, steps=result.steps,
                  rejected_steps=result.rejected_steps,
                  rhs_evaluations=result.rhs_evaluations,
                  contact_phases=result.contact_phases,
                  wall_time=result.wall_time,
                  absorber=params.absorber_type)
    if args.json:
        # allow_nan=False would raise on a NaN metric; null is what JSON readers expect.
        clean = {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                 for k, v in report.items()}
        print(json.dumps(clean))
    else:
        for name in METRIC_NAMES:
            print(f'{name:24s} {report[name]:14.8g} {METRIC_UNITS[name]}')
        print(f'{"impacts":24s} {result.impacts:14d}')
        print(f'{"wall time":24s} {result.wall_time:14.4g} s '
              f'(real-time factor {args.duration / max(result.wall_time, 1e-12):.3g})')
    sys.stdout.flush()
    if note:
        print(f'{cli.program_name("simulate")}: note: {note}', file=sys.stderr)
    return cli.EXIT_OK


def _steady_periods(args: argparse.Namespace, params: Params) -> tuple[int, str]:
    """
    Return the steady window [periods] and a note if it is the whole run.

    A window asked for (--steady-periods) that is longer than the run is refused.
    """
    period = params.excitation_period
    fit = math.floor(args.duration / period * (1.0 + 1e-12))
    if args.steady_periods is None:
        if fit >= STEADY_PERIODS:
            return STEADY_PERIODS, ''
        return STEADY_PERIODS, (
            f'the run ({args.duration:g} s) is shorter than the default steady window '
            f'({STEADY_PERIODS} excitation periods, {STEADY_PERIODS * period:.4g} s): a_ss '
            'and impacts_per_period are taken over the whole run, the transient included')
    if args.steady_periods > fit:
        most = f'at most {fit} fit' if fit >= 1 else 'not even one fits'
        raise ConfigError(f'--steady-periods {args.steady_periods}: that many excitation '
                          f'periods are {args.steady_periods * period:.4g} s, longer than the '
                          f'run (--duration {args.duration:g} s): {most}, and a_ss would '
                          'include the transient')
    return int(args.steady_periods), ''


def _require_extras(args: argparse.Namespace) -> None:
    if args.record is not None:
        extras.require_output('record', '--record')
    if args.rerun is not None:
        extras.require_output('rerun', '--rerun')
    if args.sections is not None:
        extras.require('--sections', 'plot')


def _sections_path(args: argparse.Namespace) -> Path | None:
    if args.sections is None:
        return None
    path = Path(args.sections)
    if path.exists() and not args.overwrite:
        raise ConfigError(f'--sections {path}: the file exists (--overwrite replaces it)')
    if not path.parent.is_dir():
        raise ConfigError(f'--sections {path}: no folder {path.parent}')
    return path


def _draw_sections(path: Path, params: Params, duration: float) -> None:
    # The sections need the state at every phase 0 and the impacts: a run of their own,
    # the same motion (the integrator's steps do not depend on the sample times).
    from pendimpact_ros.analysis.plots import plot_run_sections
    from pendimpact_ros.analysis.sections import run_sections

    plot_run_sections(path, run_sections(params, duration),
                      title=f'Poincaré sections: {params.absorber_type} absorber, '
                            f'{duration:g} s (colour: time)')


class _Outputs:
    """The files --record and --rerun ask for, opened before the run so errors come first."""

    def __init__(self, args: argparse.Namespace, params: Params) -> None:
        self.sample_rate = 0.0
        self._recorder: Any = None
        self._visualiser: Any = None
        if args.record is None and args.rerun is None:
            return
        if not (math.isfinite(args.sample_rate) and 0.0 < args.sample_rate <= 1e5):
            raise ConfigError(f'--sample-rate {args.sample_rate!r} is invalid: allowed is a '
                              'number in (0, 100000] [Hz]')
        self.sample_rate = float(args.sample_rate)
        from pendimpact_ros.sinks.factory import check_output_paths

        split = (int(params['record.max_size']), float(params['record.max_duration']))
        check_output_paths(args.record or '', args.rerun or '', names=('--record', '--rerun'),
                           split=split)
        try:
            if args.record is not None:
                from pendimpact_ros.recording.recorder import Recorder

                self._recorder = Recorder(args.record, params, overwrite=args.overwrite,
                                          sample_rate=self.sample_rate, max_size=split[0],
                                          max_duration=split[1])
            if args.rerun is not None:
                from pendimpact_ros.viz.visualiser import Visualiser

                self._visualiser = Visualiser(params, mode='save', path=args.rerun,
                                              overwrite=args.overwrite)
        except BaseException:
            self.close()
            raise

    def write(self, output: Output) -> None:
        if self._recorder is not None:
            self._recorder.record_output(output)
        if self._visualiser is not None:
            self._visualiser.log_output(output)

    def close(self) -> None:
        for sink in (self._recorder, self._visualiser):
            if sink is not None:
                sink.close()


if __name__ == '__main__':
    sys.exit(main())

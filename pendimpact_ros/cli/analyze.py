"""
``analyze``: periodic orbits, continuation and attractors of the absorber.

Examples::

    analyze orbit config/paper_single.yaml --json
    analyze continuation config/paper_classical.yaml --direction both
        --vary excitation.frequency=1.0:2.0:101 --out out/hysteresis
    analyze attractors config/paper_classical.yaml --grid 64 --out out/basins

The work is done by :mod:`pendimpact_ros.analysis`; this module parses, prints and
writes files.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
import re
import sys
from typing import Any, Sequence

from pendimpact_ros.cli import common as cli
from pendimpact_ros.cli import extras
from pendimpact_ros.core.errors import ConfigError
from pendimpact_ros.core.params import load

DESCRIPTION = """\
Nonlinear dynamics of the absorber, on the parameters of CONFIG and --set (as
`simulate` reads them). States are (x, dx/dt, s, ds/dt) at excitation phase 0.

  orbit         a periodic orbit by Newton shooting on the stroboscopic map, with its
                Floquet multipliers (monodromy matrix with the saltation matrix of
                every impact)
  continuation  one parameter stepped up and/or down, each point starting from the
                previous one's final state: frequency response with its jumps, and the
                bifurcation diagram
  attractors    runs from a grid of initial states grouped into attractors: the basin
                map and attractors.json

`analyze COMMAND --help` says more.

exit codes: 0 ok, 1 the analysis ran and failed (a shooting that does not converge,
an integration failure), 2 invalid input (nothing ran)"""

ORBIT_HELP = """\
Find a periodic orbit of period N excitation periods by Newton shooting on the
stroboscopic map, from the end of a settling run (from initial.state) or from
--from-state, and print it:

  period              N (the smallest; without --period, that of the settled run,
                      or 1 when it repeats with none up to 16 or with --from-state)
  state               (x, dx/dt, s, ds/dt) on the orbit at excitation phase 0
  multipliers         Floquet multipliers [re, im], largest modulus first (2 for the
                      bare structure); a contact phase on the orbit gives zeros
  stable              every multiplier inside the unit circle
  a_ss                half the peak-to-peak of x on the orbit [m]
  impacts_per_period  impacts per excitation period on the orbit
  impact_speed_max    largest contact-point speed before an impact on the orbit [m/s]
  min_gap             closest approach to a stop without impact [rad or m]; near 0:
                      near grazing; null: no such approach
  residual            max |P^N(z) - z| at the state"""


def build_parser(prog: str) -> cli.ArgumentParser:
    """Return the argument parser of ``analyze`` with its subcommands."""
    parser = cli.ArgumentParser(prog=prog, description=DESCRIPTION)
    commands = parser.add_subparsers(dest='command', metavar='COMMAND',
                                     parser_class=cli.ArgumentParser)
    commands.required = True
    orbit = commands.add_parser('orbit', help='a periodic orbit and its multipliers',
                                description=ORBIT_HELP)
    cli.add_parameter_arguments(orbit)
    orbit.add_argument('--period', type=int, default=None, metavar='N',
                       help='period of the orbit in excitation periods')
    orbit.add_argument('--from-state', metavar='x,xd,s,sd', default=None,
                       help='shoot from this state at phase 0 instead of a settled run')
    # argparse takes '-3,0,0,0' for an option (only '-3' or '-.5' look like numbers to
    # it); every option here starts with a letter, so a dash and a digit is a value.
    orbit._negative_number_matcher = re.compile(r'^-\.?\d')
    _add_settle(orbit)
    _add_output(orbit, out_help='write orbit.json there')

    cont = commands.add_parser('continuation', help='a parameter swept up and/or down',
                               description=CONTINUATION_HELP)
    cli.add_parameter_arguments(cont)
    cont.add_argument('--vary', required=True, metavar='NAME=FROM:TO:STEPS',
                      help='the parameter and its values, e.g. '
                           'excitation.frequency=1.0:2.0:101')
    cont.add_argument('--direction', choices=('up', 'down', 'both'), default='both',
                      help='sweep up, down, or up and then back down (default: %(default)s)')
    _add_settle(cont)
    cont.add_argument('--steady-periods', type=int, default=20, metavar='N',
                      help='stroboscopic samples kept per point, the last N of the '
                           'settling (default: %(default)s)')
    _add_output(cont, out_required=True,
                out_help='folder for continuation.csv, response.png, bifurcation.png, '
                         'sections.png')
    cont.add_argument('--no-plots', action='store_true', help='write the table only')

    att = commands.add_parser('attractors', help='attractors and their basins',
                              description=ATTRACTORS_HELP)
    cli.add_parameter_arguments(att)
    att.add_argument('--grid', type=int, default=32, metavar='N',
                     help='N x N initial states (default: %(default)s)')
    att.add_argument('--over', action='append', default=[], metavar='NAME=LO:HI',
                     help='a grid coordinate (x, xd, s or sd) and its range; give two, or '
                          'none for the default grid')
    att._negative_number_matcher = re.compile(r'^-\.?\d')
    _add_settle(att)
    att.add_argument('--steady-periods', type=int, default=20, metavar='N',
                     help='stroboscopic samples that decide the ending (default: '
                          '%(default)s)')
    att.add_argument('--max-periods', type=int, default=None, metavar='N',
                     help='how long a run that does not repeat goes on (default: 4 x '
                          '--settle-periods)')
    att.add_argument('--jobs', '-j', type=int, default=None, metavar='N',
                     help='local worker processes (default: all cores)')
    att.add_argument('--dask', metavar='ADDRESS',
                     help='run the grid on a Dask cluster, e.g. tcp://127.0.0.1:8786, '
                          'instead of local processes')
    att.add_argument('--connect-timeout', type=float, default=10.0, metavar='S',
                     help='seconds to wait for the Dask scheduler (default: %(default)s)')
    _add_output(att, out_required=True,
                out_help='folder for attractors.json, basins.csv, basins.png, sections.png')
    att.add_argument('--no-plots', action='store_true', help='write the tables only')
    return parser


CONTINUATION_HELP = """\
Step one parameter from FROM to TO (up), back (down), or up and then down from where
the way up ended (both). Each point starts from the previous point's final state at
excitation phase 0, settles for --settle-periods and keeps the last --steady-periods
stroboscopic samples. Writes DIR/continuation.csv, one row per point: the parameter,
direction, a_ss, a_max, impacts_per_period, impact_speed_max (steady window), period
(of the stroboscopic samples; 0 when none up to 16: quasi-periodic, chaotic or still
settling), jump (1 where a_ss jumps from the previous point), status, strobe_x_1..N;
and the plots: response.png (a_ss per branch, jumps as arrows), bifurcation.png
(stroboscopic x against the parameter), sections.png (impact map and stroboscopic
section of every point). --json prints {"parameter": NAME, "rows": [...]}, each row
with strobe_x as a list and the final state."""


ATTRACTORS_HELP = """\
Run from an N x N grid of initial states at excitation phase 0 (by default the
absorber's coordinate against its rate over the admissible range, the structure at
initial.state; --over x|xd|s|sd=LO:HI twice for another grid), settle, go on while the
stroboscopic samples do not repeat (up to --max-periods), and group the endings into
attractors: by their cycle of stroboscopic states, the impact-free motions of a
floating absorber as one neutral family, the rest by a_ss and impacts. Writes
DIR/attractors.json, one entry per attractor, the largest basin first: a_ss, period
(0: quasi-periodic or chaotic), impacts_per_period, impact_speed_max, share (of the
grid), initial_state (one grid state of its basin), state (where that run is at phase
0 once settled), neutral; DIR/basins.csv (every grid state, its attractor index or -1
for a failed run), basins.png (the map, one colour per attractor, shares in the
legend) and sections.png (impact map and stroboscopic section of each attractor).
--json prints the list of attractors.json."""


def _add_settle(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--settle-periods', type=int, default=200, metavar='N',
                        help='excitation periods a run settles for (default: %(default)s)')


def _add_output(parser: argparse.ArgumentParser, *, out_help: str,
                out_required: bool = False) -> None:
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    parser.add_argument('--out', type=Path, metavar='DIR', required=out_required,
                        help=out_help)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``analyze`` / ``pendimpact-analyze``."""
    prog = cli.program_name('analyze')
    args = build_parser(prog).parse_args(argv)
    return cli.run_main(f'{prog} {args.command}', lambda: _checked(args))


def _checked(args: argparse.Namespace) -> int:
    # orbit and continuation shoot with scipy's root finders; every plot is matplotlib's.
    if args.command in ('orbit', 'continuation'):
        extras.require(f'analyze {args.command}', 'analysis', ('scipy',))
    if not getattr(args, 'no_plots', True):
        extras.require(extras.PLOTS, 'analysis', ('matplotlib',))
    return COMMANDS[args.command](args)


def parse_state(text: str) -> tuple[float, float, float, float]:
    """Parse ``x,xd,s,sd`` (four finite numbers)."""
    parts = text.split(',')
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        values = ()
    if len(values) != 4 or not all(math.isfinite(v) for v in values):
        raise ConfigError(f'--from-state {text!r} is invalid: allowed is four finite '
                          'numbers x,xd,s,sd')
    return values[0], values[1], values[2], values[3]


def _check_settle(args: argparse.Namespace) -> None:
    if args.settle_periods < 1:
        raise ConfigError(f'--settle-periods {args.settle_periods} is invalid: allowed is '
                          'an integer >= 1')


def _orbit(args: argparse.Namespace) -> int:
    params = load(args.config, args.overrides)
    start = parse_state(args.from_state) if args.from_state is not None else None
    _check_settle(args)
    if args.period is not None and args.period < 1:
        raise ConfigError(f'--period {args.period} is invalid: allowed is an integer >= 1')
    out = _prepare_out(args.out)
    # Imported once the input is known good: scipy and the engine take a second to load.
    from pendimpact_ros.analysis.orbit import find_orbit

    orbit = find_orbit(params, period=args.period, start=start,
                       settle_periods=args.settle_periods)
    report = orbit.to_dict()
    if out is not None:
        (out / 'orbit.json').write_text(_dumps(report, indent=2) + '\n', encoding='utf-8')
    if args.json:
        print(_dumps(report))
    else:
        _print_orbit(report, 'm' if params.absorber_type == 'classical' else 'rad')
    sys.stdout.flush()
    return cli.EXIT_OK


def _print_orbit(report: dict[str, Any], gap_unit: str) -> None:
    state = ', '.join(f'{v:.10g}' for v in report['state'])
    print(f'{"period":20s} {report["period"]}')
    print(f'{"state":20s} ({state})')
    for k, (real, imag) in enumerate(report['multipliers']):
        label = 'multipliers' if k == 0 else ''
        print(f'{label:20s} {real:+.8f} {imag:+.8f}i   |{math.hypot(real, imag):.8f}|')
    print(f'{"stable":20s} {"yes" if report["stable"] else "no"}')
    for name, unit in (('a_ss', 'm'), ('impacts_per_period', '1/period'),
                       ('impact_speed_max', 'm/s'), ('min_gap', gap_unit),
                       ('residual', '')):
        value = report[name]
        shown = 'none' if value is None else f'{value:.8g} {unit}'
        print(f'{name:20s} {shown}'.rstrip())


def _continuation(args: argparse.Namespace) -> int:
    params = load(args.config, args.overrides)
    from pendimpact_ros.analysis import continuation as cont

    name, values = cont.parse_range(args.vary)
    params.with_overrides({name: float(values[0])})
    params.with_overrides({name: float(values[-1])})
    _check_settle(args)
    if not 1 <= args.steady_periods <= args.settle_periods:
        raise ConfigError(f'--steady-periods {args.steady_periods} is invalid: allowed is '
                          f'an integer in [1, --settle-periods = {args.settle_periods}]')
    out = _prepare_out(args.out)
    assert out is not None
    points = cont.continuation(params, name, values, direction=args.direction,
                               settle_periods=args.settle_periods,
                               steady_periods=args.steady_periods)
    cont.write_files(out, params, name, points, plots=not args.no_plots)
    if args.json:
        print(_dumps({'parameter': name, 'rows': [p.to_dict(name) for p in points]}))
    else:
        print(f'{name:>22s} {"dir":4s} {"a_ss":>12s} {"impacts":>8s} {"period":>6s} jump')
        for p in points:
            print(f'{p.value:22.10g} {p.direction:4s} {p.a_ss:12.6g} '
                  f'{p.impacts_per_period:8.3g} {p.period:6d} {"  ^" if p.jump else ""}'
                  + ('' if p.status == 'ok' else f'  {p.status}'))
    sys.stdout.flush()
    return cli.EXIT_OK


def _attractors(args: argparse.Namespace) -> int:
    params = load(args.config, args.overrides)
    from pendimpact_ros.analysis import attractors as att
    from pendimpact_ros.sweep import backends

    grid = att.parse_grid(params, args.grid, args.over)
    _check_settle(args)
    if not 1 <= args.steady_periods <= args.settle_periods:
        raise ConfigError(f'--steady-periods {args.steady_periods} is invalid: allowed is '
                          f'an integer in [1, --settle-periods = {args.settle_periods}]')
    if args.max_periods is not None and args.max_periods < args.settle_periods:
        raise ConfigError(f'--max-periods {args.max_periods} is invalid: allowed is an '
                          f'integer >= --settle-periods = {args.settle_periods}')
    if args.jobs is not None and args.dask:
        raise ConfigError('--jobs is for local workers (a Dask cluster has its own)')
    if args.jobs is not None and args.jobs < 1:
        raise ConfigError(f'--jobs {args.jobs} is invalid: allowed is an integer >= 1')
    if args.dask:
        extras.require('--dask', 'dask')
    out = _prepare_out(args.out)
    assert out is not None
    if not args.dask:
        # The local workers are forked next: they inherit the engine loaded here.
        att.warm_up(params)
    jobs = None if args.dask else min(args.jobs or backends.default_jobs(),
                                      grid.size * grid.size)
    with backends.open_executor(jobs=jobs, dask=args.dask,
                                timeout=args.connect_timeout) as pool:
        basins = att.find_attractors(params, grid, settle_periods=args.settle_periods,
                                     steady_periods=args.steady_periods,
                                     max_periods=args.max_periods, executor=pool)
    report = [a.to_dict() for a in basins.attractors]
    (out / 'attractors.json').write_text(_dumps(report, indent=2) + '\n', encoding='utf-8')
    att.write_csv(out / 'basins.csv', basins)
    if not args.no_plots:
        from pendimpact_ros.analysis import plots

        plots.plot_basins(out / 'basins.png', basins.labels, grid.axes, grid.ranges,
                          [a.label() for a in basins.attractors],
                          absorber=params.absorber_type)
        plots.plot_attractor_sections(out / 'sections.png', basins.attractors)
    if args.json:
        print(_dumps(report))
    else:
        for k, a in enumerate(basins.attractors):
            print(f'{k:3d}  {a.label()}')
        failed = int(sum(e.status != 'ok' for e in basins.endings))
        if failed:
            print(f'     {failed} run(s) failed')
    sys.stdout.flush()
    return cli.EXIT_OK


def _prepare_out(out: Path | None) -> Path | None:
    if out is None:
        return None
    if out.exists() and not out.is_dir():
        raise ConfigError(f'--out {out}: exists and is not a folder')
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f'--out {out}: cannot create the folder: {exc.strerror}') from None
    return out


def _clean(value: Any) -> Any:
    # JSON has no NaN or infinity: null is what readers expect.
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    return value


def _dumps(value: Any, indent: int | None = None) -> str:
    return json.dumps(_clean(value), indent=indent)


COMMANDS = {
    'orbit': _orbit,
    'continuation': _continuation,
    'attractors': _attractors,
}


if __name__ == '__main__':
    sys.exit(main())

"""
``replay``: run a log through the model again and say whether it is what the model produces.

Example: ``replay run.mcap`` (exit 0: it is; 1: it is not, from the time printed).
"""

from __future__ import annotations

import argparse
import sys
from typing import Sequence

from pendimpact_ros.cli import common as cli
from pendimpact_ros.cli import extras
from pendimpact_ros.core.errors import RecorderError

#: Default --tolerance: far above round-off, far below any change a model makes.
TOLERANCE = 1e-9

DESCRIPTION = f"""\
Re-simulate an MCAP log written by the node (record.path) or by simulate --record:
from the parameters it started with, the parameter sets of the run (ros2 param set,
the excitation topic), the external_force and joint_commands commands and the ~/reset
calls, each at the simulated time it took effect, advancing the engine to the times
the node advanced it to. Then compare the result with the log's joint_states and
impacts: print the largest difference of position, velocity and effort per joint, and
where the two first part. A log cut short (a writer killed, mcap-recover's output) is
replayed up to where it ends. docs/replay.md says what is compared and why it matches
bit for bit.

exit codes: 0 the log is what the model produces (every difference within
--tolerance, default {TOLERANCE:g}), 1 it is not (the time they part is printed),
2 the log cannot be read or replayed (one line), invalid arguments or a missing extra"""

#: Units of position, velocity and effort, by joint.
UNITS = {'main_mass_joint': ('m', 'm/s', 'N'), 'pendulum_joint': ('rad', 'rad/s', 'N m'),
         'ball_joint': ('m', 'm/s', 'N')}


def build_parser(prog: str) -> cli.ArgumentParser:
    """Return the argument parser of ``replay``."""
    parser = cli.ArgumentParser(prog=prog, description=DESCRIPTION)
    parser.add_argument('log', metavar='LOG.mcap', help='the log to replay')
    parser.add_argument('--tolerance', type=float, default=TOLERANCE, metavar='TOL',
                        help="largest difference accepted, in each value's unit "
                             f'(default {TOLERANCE:g})')
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``replay`` / ``pendimpact-replay``."""
    prog = cli.program_name('replay')
    args = build_parser(prog).parse_args(argv)
    return cli.run_main(prog, lambda: _replay(prog, args))


def _replay(prog: str, args: argparse.Namespace) -> int:
    extras.require('replay', 'record')
    from pendimpact_ros.core.replay import QUANTITIES, replay
    from pendimpact_ros.node.commands import external_force_error
    from pendimpact_ros.recording.replay_log import read

    try:
        log = read(args.log)
    except RecorderError as exc:
        # A log that cannot be replayed is bad input, not a log that fails the check.
        print(f'{prog}: {exc}', file=sys.stderr)
        return cli.EXIT_USAGE
    result = replay(log.inputs, log.recorded, tolerance=args.tolerance,
                    check_force=external_force_error)
    end = '' if log.complete else f'; cut short, replayed up to its end ({log.stopped})'
    print(f'{args.log}: {result.samples} samples to t = {result.end:.9g} s and '
          f'{result.impacts} impacts compared (written by version {log.version}){end}')
    print('largest difference per joint:')
    for joint, largest in result.largest.items():
        units = UNITS.get(joint, ('', '', ''))
        print(f'  {joint}: ' + ', '.join(
            f'{q} {largest[q]:.3g} {u}'.rstrip() for q, u in zip(QUANTITIES, units)))
    if result.parting is None:
        print(f'the log is what the model produces (tolerance {args.tolerance:g})')
        return cli.EXIT_OK
    print(f'the log and the model part at t = {result.parting.t:.9g} s: '
          f'{result.parting.what} (tolerance {args.tolerance:g})')
    return cli.EXIT_FAILED


if __name__ == '__main__':
    sys.exit(main())

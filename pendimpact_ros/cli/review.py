"""
``review``: a log the node or ``simulate --record`` wrote, in the live Rerun views.

Example: ``review run.mcap --save run.rrd``, then ``rerun run.rrd``.
"""

from __future__ import annotations

import argparse
import sys
from typing import Sequence

from pendimpact_ros.cli import common as cli
from pendimpact_ros.cli import extras

DESCRIPTION = """\
Replay an MCAP log written by the node (record.path) or by simulate --record in the
views of the live Rerun visualiser: the time series of the main mass and the absorber
with the impacts marked, the phase map dx/dt(x), the animated mechanism and the event
log. Works offline, without ROS. A recording split into files (record.max_size,
record.max_duration) is read whole, in order, from its first file NAME_0.mcap, from
the record.path it was recorded with (NAME.mcap) or from the folder that holds it; a
later file of the set alone is read alone.

exit codes: 0 ok, 1 the log cannot be read or the output cannot be written,
2 invalid arguments, OUT.rrd exists (--overwrite replaces it) or a missing extra"""


def build_parser(prog: str) -> cli.ArgumentParser:
    """Return the argument parser of ``review``."""
    parser = cli.ArgumentParser(prog=prog, description=DESCRIPTION)
    parser.add_argument('log', metavar='RUN.mcap',
                        help='the log to replay: a file, a split set (its first file, its '
                             'record.path) or a folder holding one log')
    where = parser.add_mutually_exclusive_group(required=True)
    where.add_argument('--save', metavar='OUT.rrd', help='write the views to an .rrd file')
    where.add_argument('--spawn', action='store_true', help='start a Rerun viewer and show them')
    where.add_argument('--connect', metavar='URL', nargs='?', const='',
                       help='send them to a running viewer (default: '
                            'rerun+http://127.0.0.1:9876/proxy)')
    parser.add_argument('--overwrite', action='store_true', help='let --save replace a file')
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``review`` / ``pendimpact-review``."""
    prog = cli.program_name('review')
    args = build_parser(prog).parse_args(argv)
    return cli.run_main(prog, lambda: _review(args))


def _review(args: argparse.Namespace) -> int:
    extras.require('review', 'viz')
    from pendimpact_ros.recording.reader import review

    if args.save is not None:
        run = review(args.log, mode='save', out=args.save, overwrite=args.overwrite)
        where = args.save
    elif args.spawn:
        run = review(args.log, mode='spawn')
        where = 'a new viewer'
    else:
        run = review(args.log, mode='connect', url=args.connect)
        where = args.connect or 'the viewer at rerun+http://127.0.0.1:9876/proxy'
    duration = run.samples[-1, 0] - run.samples[0, 0] if len(run.samples) else 0.0
    files = f' ({len(run.files)} files, {run.files[0]} to {run.files[-1]})' \
        if len(run.files) > 1 else ''
    print(f'{args.log}{files}: {len(run.samples)} samples over {duration:.6g} s, '
          f'{len(run.impacts)} impacts, {len(run.commands)} commands -> {where}')
    return cli.EXIT_OK


if __name__ == '__main__':
    sys.exit(main())

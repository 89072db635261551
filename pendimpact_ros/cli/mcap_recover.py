"""
``mcap-recover BROKEN.mcap FIXED.mcap``: rebuild a log whose writer was killed.

The arguments and the report; the work is :func:`pendimpact_ros.recording.recover.recover`.
"""

from __future__ import annotations

import argparse
import sys
from typing import Sequence

from pendimpact_ros.cli import common as cli
from pendimpact_ros.cli import extras

DESCRIPTION = """\
Rebuild an MCAP log whose writer was killed: keep every complete chunk (and the
schemas, channels and metadata records written before it) and write them to FIXED as a
complete file that every reader opens. Prints how many messages were saved.

A split recording (record.max_size, record.max_duration: NAME_0.mcap, NAME_1.mcap, ...)
is recovered one file at a time: a killed writer leaves only its last file without a
summary. FIXED keeps the file's place in the set (its pendimpact.split record): moved
over BROKEN, the set reads whole again in review.

exit codes: 0 ok, 1 BROKEN cannot be read (no MCAP header) or FIXED cannot be written,
2 invalid arguments, FIXED exists (--overwrite replaces it) or a missing extra"""


def build_parser(prog: str) -> cli.ArgumentParser:
    """Return the argument parser of ``mcap-recover``."""
    parser = cli.ArgumentParser(prog=prog, description=DESCRIPTION)
    parser.add_argument('broken', metavar='BROKEN.mcap', help='the log to rebuild')
    parser.add_argument('fixed', metavar='FIXED.mcap', help='the new file to write')
    parser.add_argument('--overwrite', action='store_true', help='let FIXED replace a file')
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``mcap-recover`` / ``pendimpact-mcap-recover``."""
    prog = cli.program_name('mcap-recover')
    args = build_parser(prog).parse_args(argv)
    return cli.run_main(prog, lambda: _recover(args))


def _recover(args: argparse.Namespace) -> int:
    extras.require('mcap-recover', 'record')
    from pendimpact_ros.recording.recover import recover

    from pendimpact_ros.recording.split_log import split_record

    result = recover(args.broken, args.fixed, overwrite=args.overwrite)
    state = ('the file was complete' if result.complete
             else f'the rest was lost ({result.stopped or "the file ends there"})')
    place = split_record(args.broken)
    member = '' if place is None else (
        f'; {args.broken} is file {place.get("index", "?")} of a split recording: '
        f'`mv {args.fixed} {args.broken}` puts it back in the set')
    print(f'{args.fixed}: saved {result.messages} messages on {result.channels} channels '
          f'from {result.chunks} complete chunks, {result.metadata} metadata records; '
          f'{state}{member}')
    return cli.EXIT_OK


if __name__ == '__main__':
    sys.exit(main())

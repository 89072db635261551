"""
``urdf --params-file F``: print the URDF the node publishes on robot_description.

For robot_state_publisher, which takes the URDF as its ``robot_description`` parameter:
a launch file runs this program in a ``Command`` substitution (launch/sim.launch.py).
The text is :func:`pendimpact_ros.core.geometry.robot_description` of the parameters the
files give, exactly what the node started on the same files publishes, with the bare
link names (robot_state_publisher's ``frame_prefix`` and the node's ``tf.frame_prefix``
put the rig's prefix in front of the frames, not in the URDF).
"""

from __future__ import annotations

import argparse
import sys
from typing import Any, Sequence

from pendimpact_ros.cli import common as cli
from pendimpact_ros.core.errors import ConfigError
from pendimpact_ros.core.geometry import robot_description
from pendimpact_ros.core.param_specs import spec
from pendimpact_ros.core.params import NODE_NAME, Params, parse_overrides, read_param_file

DESCRIPTION = f"""\
Print the URDF of the mechanism a parameter file describes: what node {NODE_NAME}
publishes on robot_description when it starts on the same files, for
robot_state_publisher's robot_description parameter (a launch Command).

Files are merged in order, then --set overrides, as the node does with
--ros-args --params-file F ... -p NAME:=VALUE; without a file, the built-in paper values.

exit codes: 0 ok, 2 invalid arguments or parameters (one line on stderr)"""


def build_parser(prog: str) -> cli.ArgumentParser:
    """Return the argument parser of ``urdf``."""
    parser = cli.ArgumentParser(prog=prog, description=DESCRIPTION)
    parser.add_argument(
        '--params-file', dest='files', action='append', default=[], metavar='FILE',
        help=f'ROS 2 parameter file with a {NODE_NAME}: (or /**:) section (repeatable)')
    parser.add_argument(
        '--set', dest='overrides', action='append', default=[], metavar='NAME=VALUE',
        help='override one parameter, e.g. --set absorber.type=double (repeatable; VALUE '
             'in YAML syntax)')
    return parser


def load(files: Sequence[str], overrides: Sequence[str]) -> Params:
    """Return the parameters of ``files`` merged in order, then ``overrides``."""
    values: dict[str, Any] = {}
    for path in files:
        for name, value in read_param_file(path).items():
            try:
                spec(name).check(value)
            except ConfigError as exc:
                raise ConfigError(f'{path}: {exc}') from None
            values[name] = value
    values.update(parse_overrides(overrides))
    return Params(values)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``urdf`` / ``pendimpact-urdf``."""
    prog = cli.program_name('urdf')
    args = build_parser(prog).parse_args(argv)
    return cli.run_main(prog, lambda: _print(args))


def _print(args: argparse.Namespace) -> int:
    sys.stdout.write(robot_description(load(args.files, args.overrides)))
    sys.stdout.flush()
    return cli.EXIT_OK


if __name__ == '__main__':
    sys.exit(main())

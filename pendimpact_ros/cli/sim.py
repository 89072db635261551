"""
``sim``: the simulator node as a program (``ros2 run pendimpact_ros sim``).

What happens here, before ROS starts: ``--help`` and ``--version``; the ``ros`` extra
(rclpy and the message packages) looked up; every ``-p NAME:=VALUE`` on the command
line checked against the node's parameters, a misspelt name refused with the nearest
one (ROS itself would ignore it silently), and a value rcl cannot parse refused in one
line (rcl would end in a traceback); and the signals taken over, so that once
the node has begun to stop, another SIGINT or SIGTERM changes nothing. Then the node
runs (:func:`pendimpact_ros.node.process.main`).
"""

from __future__ import annotations

import importlib
import signal
import sys
from types import FrameType
from typing import Sequence

from pendimpact_ros import __version__
from pendimpact_ros.cli import common as cli
from pendimpact_ros.cli import extras
from pendimpact_ros.core.errors import ConfigError
from pendimpact_ros.core.param_specs import SPEC_BY_NAME, unknown_name_message
from pendimpact_ros.core.params import NODE_NAME
from pendimpact_ros.core.yaml_files import quote
import yaml

USAGE = """\
usage: {prog} [-h] [--version] [--ros-args [--params-file FILE] [-p NAME:=VALUE]...
           [-r __ns:=/NAMESPACE] [-r __node:=NAME] ...]

The absorber simulated in real time as the ROS 2 node {node}: joint_states,
main_mass/accel and impacts out; excitation, external_force, joint_commands (ros2_control's
topic interface) and the services ~/reset, ~/pause, ~/step in (docs/node.md); with
sim.lockstep:=true each joint command or ~/step advances one period (docs/ros2_control.md).
Parameters come from a parameter file (config/paper_single.yaml) and -p;
docs/parameters.md lists them all, and `ros2 param describe /{node} NAME` tells one's
unit and range. A -p name the node does not have is refused.

  {prog} --ros-args --params-file config/paper_single.yaml -p sim.publish_rate:=1000.0

-p foxglove.mode:=serve opens a live session in the Foxglove app on
ws://127.0.0.1:8765 (docs/foxglove.md).

It runs until SIGINT (Ctrl-C) or SIGTERM, which stop it cleanly (a log written to
record.path is closed); a second signal while it stops changes nothing.

exit codes: 0 stopped by a signal, 1 a failure at start (a log that cannot be
created), 2 invalid parameters, an existing record.path (record.overwrite:=true
replaces it), a foxglove.port in use or a missing extra (nothing ran)"""

#: Parameters rclpy declares on every node, which -p may set as well.
ROS_NODE_PARAMETERS = ('use_sim_time', 'start_type_description_service')
#: ROS arguments that take a value (the next argument), besides -p and -r.
_VALUED = {'--params-file', '--log-level', '--log-config-file', '--enclave', '-e',
           '--log-file-name'}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``sim`` / ``pendimpact-sim``."""
    prog = cli.program_name('sim')
    args = list(sys.argv[1:] if argv is None else argv)
    own, rules, node_name = split_arguments(args)
    if '-h' in own or '--help' in own:
        print(USAGE.format(prog=prog, node=NODE_NAME))
        return cli.EXIT_OK
    if '--version' in own:
        print(f'{prog} {__version__}')
        return cli.EXIT_OK
    if own:
        print(f'{prog}: error: unrecognized arguments: {" ".join(own)} (parameters go after '
              '--ros-args: --params-file FILE, -p NAME:=VALUE; see --help)', file=sys.stderr)
        return cli.EXIT_USAGE
    refused = cli.run_main(prog, lambda: _check(rules, node_name))
    if refused != cli.EXIT_OK:
        return refused
    guard = StopGuard()
    guard.install()
    try:
        # By name: node/ is rclpy's, checked apart (test/lint/test_mypy.py).
        process = importlib.import_module('pendimpact_ros.node.process')
        code: int = process.main(None if argv is None else [prog, *args])
        return code
    except KeyboardInterrupt:
        # A signal before the node was up (while importing or compiling): stopped as asked.
        return cli.EXIT_OK
    finally:
        guard.hold()


def split_arguments(args: Sequence[str]) -> tuple[list[str], list[str], str]:
    """
    Split a command line into the program's own arguments and its ROS arguments.

    Returns the arguments outside every ``--ros-args ... [--]`` section, the parameter
    rules given with ``-p``/``--param`` (``NAME:=VALUE``, possibly ``NODE:NAME:=VALUE``),
    and the node's name (``-r __node:=NAME`` or the default).
    """
    own: list[str] = []
    rules: list[str] = []
    node_name = NODE_NAME
    inside = False
    it = iter(args)
    for arg in it:
        if arg == '--ros-args':
            inside = True
        elif not inside:
            own.append(arg)
        elif arg == '--':
            inside = False
        elif arg in ('-p', '--param'):
            rules.append(next(it, ''))
        elif arg in ('-r', '--remap'):
            rule = next(it, '')
            source, _, target = rule.partition(':=')
            if source.rsplit(':', 1)[-1] == '__node' and target:
                node_name = target
        elif arg in _VALUED:
            next(it, None)
    return own, rules, node_name


def check_parameter_rules(rules: Sequence[str], node_name: str = NODE_NAME) -> None:
    """
    Refuse a ``-p`` rule rcl cannot parse, or that names no parameter of the node.

    A rule for another node (``other:NAME:=VALUE``) names that node's business, but its
    value is parsed by this process's rcl as well. Values that parse are checked by the
    node, with the rest of its parameters.

    Raises
    ------
    ConfigError
        Saying which rule and why, in one line.

    """
    for rule in rules:
        target, found, value = rule.partition(':=')
        if not found:
            continue        # rcl itself refuses a rule without ':='
        problem = value_problem(value)
        if problem:
            raise ConfigError(f'-p {quote(rule)}: {problem}')
        node, _, name = target.rpartition(':')
        if node and node.rsplit('/', 1)[-1] not in (node_name, NODE_NAME):
            continue
        if name not in SPEC_BY_NAME and name not in ROS_NODE_PARAMETERS:
            raise ConfigError(unknown_name_message(name, f'-p {rule}: '))


def value_problem(text: str) -> str:
    """
    Say why rcl would refuse ``text`` as the value of a ``-p`` rule ('' if it would not).

    rcl reads the value as one YAML value: a scalar, or a list of scalars of one type.
    Anything else (broken YAML, a mapping, nothing, a list of mixed types) makes
    ``rclpy.init`` raise, with a traceback.
    """
    if not text.strip() or text.strip() in ('---', '...', '|', '>'):
        return 'no value after :='
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        where = '' if mark is None else f' at column {mark.column + 1}'
        problem = getattr(exc, 'problem', None) or 'invalid'
        return (f'the value is not valid YAML{where} ({problem}); a string with special '
                'characters of YAML goes in quotes, as -p \'record.path:="[1].mcap"\'')
    if isinstance(value, dict):
        return 'the value is a mapping; a parameter takes a number, a string, a bool or a list'
    if isinstance(value, list):
        kinds = {type(item) for item in value}
        if dict in kinds or len(kinds) > 1:
            return ('the list mixes types (write every number with a decimal point: '
                    '[0.0, 1.5])')
    return ''


def _check(rules: Sequence[str], node_name: str) -> int:
    extras.require('sim', 'ros')
    check_parameter_rules(rules, node_name)
    return cli.EXIT_OK


class StopGuard:
    """
    The first SIGINT or SIGTERM stops the program; the ones after it change nothing.

    rclpy installs its own handler when it initialises, which shuts the context down
    and then calls the handler that was there before: this one. The first signal
    raises KeyboardInterrupt, as Python's own handler of SIGINT does, and the node
    stops (closing its log). Every later one is ignored: a second SIGINT (the
    terminal's and ``ros2 launch``'s both arrive) would otherwise raise
    KeyboardInterrupt in the middle of closing the log, or kill the process while the
    interpreter exits, and ``ros2 launch`` would report the node as died.
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.stopping = False

    def install(self) -> None:
        """Take over SIGINT and SIGTERM (call before rclpy.init)."""
        for signum in self.SIGNALS:
            signal.signal(signum, self._on_signal)

    def hold(self) -> None:
        """Ignore SIGINT and SIGTERM from now on, to the end of the process."""
        self.stopping = True
        for signum in self.SIGNALS:
            # SIG_IGN, unlike a Python handler, stays in force while the interpreter
            # finalises (which puts back the default action of handled signals).
            signal.signal(signum, signal.SIG_IGN)

    def _on_signal(self, signum: int, frame: FrameType | None) -> None:
        if self.stopping:
            return
        self.stopping = True
        raise KeyboardInterrupt


if __name__ == '__main__':
    sys.exit(main())

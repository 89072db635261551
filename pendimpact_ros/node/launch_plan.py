"""
What the launch files start, as data: the processes, their parameters and arguments.

launch/sim.launch.py (one rig) and launch/two_rigs.launch.py (two, in namespaces) are
thin: they declare :data:`SIM_ARGUMENTS` (or :data:`TWO_RIG_ARGUMENTS`), read their
values, ask :func:`sim` (or :func:`two_rigs`) what to start, and turn each
:class:`Process` into a launch_ros ``Node``. The decisions live here, where the tests
reach them without launch and launch_ros (which have no PyPI wheels): which parameter
each argument sets, when robot_state_publisher and RViz start and with what, and the
frame prefix of each rig. This module imports no ROS package.

An argument left empty leaves the parameter files' value; a value is checked as the
node would check the parameter it sets, and a bad one is refused with one line
(:class:`~pendimpact_ros.core.errors.ConfigError`) before anything starts.

One source per frame: with ``robot_state_publisher:=true`` it publishes ``/tf`` from
``joint_states`` and the node's own ``/tf`` is off (``tf.rate`` 0); both put the rig's
``frame_prefix`` in front of every frame, and both read the URDF with bare link names.
"""

from __future__ import annotations

import dataclasses
import os
import shlex
import tempfile
from typing import Any, Mapping

from pendimpact_ros.core.errors import ConfigError
from pendimpact_ros.core.param_specs import LOG_TIMES, RERUN_MODES, spec
from pendimpact_ros.core.params import NODE_NAME, Params
import yaml

PACKAGE = 'pendimpact_ros'
#: The levels rcutils knows (``--ros-args --log-level``).
LOG_LEVELS = ('debug', 'info', 'warn', 'error', 'fatal')
#: The RViz configuration the package installs (share/pendimpact_ros/config/rviz/).
RVIZ_CONFIG = os.path.join('config', 'rviz', 'pendimpact.rviz')


@dataclasses.dataclass(frozen=True)
class Argument:
    """One launch argument: its name, default and description."""

    name: str
    default: str
    description: str
    choices: tuple[str, ...] = ()


# Launch arguments that set a node parameter (empty: the files' value), by parameter.
_PARAMETER_ARGUMENTS = {
    'real_time_factor': 'sim.real_time_factor',
    'publish_rate': 'sim.publish_rate',
    'publish_clock': 'sim.publish_clock',
    'tf_rate': 'tf.rate',
    'record_path': 'record.path',
    'record_log_time': 'record.log_time',
    'rerun_mode': 'rerun.mode',
}

_COMMON = (
    Argument('use_sim_time', 'true', 'robot_state_publisher and RViz follow /clock (the '
             "node's stamps are simulated time)", ('true', 'false')),
    Argument('real_time_factor', '', "sim.real_time_factor (empty: the file's)"),
    Argument('publish_rate', '', "sim.publish_rate [Hz] (empty: the file's)"),
    Argument('publish_clock', '', "sim.publish_clock (empty: the file's)",
             ('', 'true', 'false')),
    Argument('tf_rate', '', "tf.rate [Hz] of the node's /tf (empty: the file's; 0 with "
             'robot_state_publisher:=true)'),
    Argument('record_log_time', '', "record.log_time (empty: the file's)", ('', *LOG_TIMES)),
    Argument('rerun_mode', '', "rerun.mode (empty: the file's)", ('', *RERUN_MODES)),
    Argument('log_level', 'info', 'log level of every node started', LOG_LEVELS),
    Argument('robot_state_publisher', 'false', 'start robot_state_publisher on the URDF '
             '(the urdf program): it publishes /tf from joint_states instead of the node',
             ('true', 'false')),
)

#: The arguments of launch/sim.launch.py.
SIM_ARGUMENTS = (
    Argument('params_file', '', 'ROS 2 parameter file with a pendimpact_sim: section '
             '(empty: the installed config/paper_single.yaml)'),
    Argument('namespace', '', 'namespace of the rig (its nodes and relative topics)'),
    Argument('frame_prefix', '', 'prefix of its tf frames (empty: NAMESPACE/ in a '
             'namespace, none without)'),
    *_COMMON,
    Argument('record_path', '', "record.path: MCAP file to record to (empty: the file's)"),
    Argument('rviz', 'false', 'start RViz on the shipped config/rviz/pendimpact.rviz',
             ('true', 'false')),
)

#: The arguments of launch/two_rigs.launch.py: a parameter file per rig, the rest shared.
TWO_RIG_ARGUMENTS = (
    Argument('rig1_params_file', '', 'parameter file of /rig1 (empty: config/paper_single.yaml)'),
    Argument('rig2_params_file', '', 'parameter file of /rig2 (empty: config/paper_double.yaml)'),
    *_COMMON,
    Argument('record_dir', '', 'folder to record each rig to, as RIG.mcap (empty: no log)'),
)

#: The rigs of launch/two_rigs.launch.py: namespace and default parameter file.
TWO_RIGS = (('rig1', 'paper_single.yaml'), ('rig2', 'paper_double.yaml'))


@dataclasses.dataclass(frozen=True)
class Process:
    """
    One node to start, as launch_ros' ``Node`` takes it.

    Attributes
    ----------
    package, executable, name, namespace
        What to run and the node's name and namespace (``''``: none).
    arguments, ros_arguments
        The program's own arguments (before ``--ros-args``), and its ``--ros-args`` (the
        log level).
    parameters, urdf_command
        Parameter files, then one mapping of values (later ones win); and for
        robot_state_publisher the command whose output is its ``robot_description``
        parameter (a launch ``Command``), else None.

    """

    package: str
    executable: str
    name: str
    namespace: str
    parameters: tuple[Any, ...]
    arguments: tuple[str, ...] = ()
    ros_arguments: tuple[str, ...] = ()
    urdf_command: tuple[str, ...] | None = None


def _argument(name: str) -> Argument:
    return next(a for a in (*SIM_ARGUMENTS, *TWO_RIG_ARGUMENTS) if a.name == name)


def _value(args: Mapping[str, str], name: str) -> str:
    """Return argument ``name`` as given, or its default (launch fills in every one)."""
    return args.get(name, _argument(name).default).strip()


def _flag(args: Mapping[str, str], name: str) -> bool:
    value = _value(args, name).lower()
    if value not in ('true', 'false'):
        raise ConfigError(f'launch argument {name}:={_value(args, name)!r} is invalid: '
                          'allowed is true or false')
    return value == 'true'


def _choice(args: Mapping[str, str], argument: Argument) -> str:
    value = _value(args, argument.name)
    if argument.choices and value not in argument.choices:
        raise ConfigError(f'launch argument {argument.name}:={value!r} is invalid: allowed '
                          'is one of ' + ', '.join(repr(c) for c in argument.choices if c))
    return value


def node_overrides(args: Mapping[str, str]) -> dict[str, Any]:
    """Return the node parameters the launch arguments set, checked as the node would."""
    values: dict[str, Any] = {}
    for argument, name in _PARAMETER_ARGUMENTS.items():
        text = args.get(argument, '').strip()
        if not text:
            continue
        parameter = spec(name)
        raw: Any = text
        if parameter.kind == 'float':
            try:
                raw = float(text)
            except ValueError:
                pass
        elif parameter.kind == 'bool' and text.lower() in ('true', 'false'):
            raw = text.lower() == 'true'
        try:
            values[name] = parameter.check(raw)
        except ConfigError as exc:
            raise ConfigError(f'launch argument {argument}:={text!r}: {exc}') from None
    return values


def default_prefix(namespace: str) -> str:
    """Return the frame prefix of a rig in ``namespace``: ``'rig1/'``, or none at the root."""
    ns = namespace.strip('/')
    return f'{ns}/' if ns else ''


def rig(args: Mapping[str, str], *, share: str, lib: str, namespace: str, params_file: str,
        frame_prefix: str, record_path: str = '') -> list[Process]:
    """
    Return the processes of one rig: the node, and robot_state_publisher if asked for.

    ``share`` and ``lib``: the package's installed share/pendimpact_ros and
    lib/pendimpact_ros folders (where the configs and the programs are).
    """
    for argument in _COMMON:
        if argument.choices:
            _choice(args, argument)
    level = _choice(args, _argument('log_level'))
    use_sim_time = _flag(args, 'use_sim_time')
    state_publisher = _flag(args, 'robot_state_publisher')
    files = (params_file,) if params_file else (os.path.join(share, 'config',
                                                             'paper_single.yaml'),)
    overrides = node_overrides(args)
    if record_path:
        overrides['record.path'] = record_path
    # Checked as the node will check it (no leading /, no spaces), before anything starts.
    Params({'tf.frame_prefix': frame_prefix})
    overrides['tf.frame_prefix'] = frame_prefix
    if state_publisher:
        overrides['tf.rate'] = 0.0     # one source per frame: robot_state_publisher's
    ros_arguments = ('--log-level', level)
    processes = [Process(PACKAGE, 'sim', NODE_NAME, namespace, (*files, overrides),
                         ros_arguments=ros_arguments)]
    if state_publisher:
        command = [os.path.join(lib, 'urdf')]
        for path in files:
            command += ['--params-file', path]
        processes.append(Process(
            'robot_state_publisher', 'robot_state_publisher', 'robot_state_publisher',
            namespace, ({'frame_prefix': frame_prefix, 'use_sim_time': use_sim_time},),
            ros_arguments=ros_arguments, urdf_command=tuple(command)))
    return processes


def sim(args: Mapping[str, str], *, share: str, lib: str,
        workdir: str | None = None) -> list[Process]:
    """
    Return what launch/sim.launch.py starts for the launch arguments ``args``.

    ``workdir``: where the RViz configuration of a rig with a prefix or a namespace is
    written (:func:`rviz_config`; default: a new temporary folder).
    """
    namespace = args.get('namespace', '').strip()
    prefix = args.get('frame_prefix', '').strip() or default_prefix(namespace)
    processes = rig(args, share=share, lib=lib, namespace=namespace,
                    params_file=args.get('params_file', '').strip(), frame_prefix=prefix,
                    record_path=args.get('record_path', '').strip())
    if _flag(args, 'rviz'):
        config = os.path.join(share, RVIZ_CONFIG)
        if prefix or namespace:
            with open(config, encoding='utf-8') as stream:
                text = rviz_config(stream.read(), prefix=prefix, namespace=namespace)
            folder = workdir if workdir is not None else tempfile.mkdtemp(prefix='pendimpact_')
            config = os.path.join(folder, 'pendimpact.rviz')
            with open(config, 'w', encoding='utf-8') as stream:
                stream.write(text)
        processes.append(Process(
            'rviz2', 'rviz2', 'rviz2', namespace,
            ({'use_sim_time': _flag(args, 'use_sim_time')},), arguments=('-d', config),
            ros_arguments=('--log-level', _choice(args, _argument('log_level')))))
    return processes


def two_rigs(args: Mapping[str, str], *, share: str, lib: str) -> list[Process]:
    """Return what launch/two_rigs.launch.py starts: each rig in its namespace."""
    processes: list[Process] = []
    folder = args.get('record_dir', '').strip()
    for index, (namespace, default) in enumerate(TWO_RIGS):
        params_file = (args.get(f'{namespace}_params_file', '').strip()
                       or os.path.join(share, 'config', default))
        # /clock is global: two rigs' simulated times on it would make it jump back and
        # forth, so only the first rig publishes it (the publish_clock argument is its).
        rig_args = dict(args) if index == 0 else {**args, 'publish_clock': 'false'}
        processes += rig(rig_args, share=share, lib=lib, namespace=namespace,
                         params_file=params_file, frame_prefix=default_prefix(namespace),
                         record_path=os.path.join(folder, f'{namespace}.mcap') if folder else '')
    return processes


def rviz_config(template: str, *, prefix: str, namespace: str) -> str:
    """
    Return the shipped RViz configuration ``template`` for a rig's prefix and namespace.

    Its fixed frame and the RobotModel's TF prefix get the rig's frame prefix, and the
    RobotModel reads the rig's robot_description.
    """
    config = yaml.safe_load(template)
    manager = config['Visualization Manager']
    manager['Global Options']['Fixed Frame'] = prefix + 'world'
    topic = '/' + '/'.join(p for p in (namespace.strip('/'), 'robot_description') if p)
    for display in manager['Displays']:
        if display.get('Class') == 'rviz_default_plugins/RobotModel':
            display['TF Prefix'] = prefix.rstrip('/')
            display['Description Topic']['Value'] = topic
    return str(yaml.safe_dump(config, sort_keys=False))


def parameter_files(process: Process, folder: str) -> list[str]:
    """
    Return the parameter files of ``process``, its mapping of values written to ``folder``.

    A file, not the mapping itself, goes to launch_ros: launch_ros reads every string in
    a mapping as YAML, which would make ``tf.frame_prefix: ''`` nothing and
    ``rerun.mode: off`` false; a file written here keeps each value's type.
    """
    paths = []
    for index, parameters in enumerate(process.parameters):
        if isinstance(parameters, Mapping):
            where = (process.namespace or 'root').strip('/').replace('/', '_')
            path = os.path.join(folder, f'{where}_{process.name}_{index}.yaml')
            with open(path, 'w', encoding='utf-8') as stream:
                yaml.safe_dump({'/**': {'ros__parameters': dict(parameters)}}, stream)
            paths.append(path)
        else:
            paths.append(str(parameters))
    return paths


def command_text(command: tuple[str, ...]) -> str:
    """Return a command as the one string a launch ``Command`` substitution splits."""
    return ' '.join(shlex.quote(part) for part in command)

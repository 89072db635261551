"""
ROS 2 parameter files as ROS reads them: the rules of its parser, checked without ROS.

``sim`` hands its ``--params-file`` files to rclpy, whose parser (rcl_yaml_param_parser)
ends the process with a traceback for a file it refuses. :func:`check_param_files` reads
each file first, within the limits of :mod:`pendimpact_ros.core.yaml_files` and under the
rules below, so that a file that breaks one ends ``sim`` with one line (exit code 2)
before rclpy sees it. ``simulate`` and ``sweep`` read parameter files through the same
rules (:func:`read_sections`), so that a file works for every program or for none.

The rules, as ROS 2 Jazzy's parser applies them (test/faults/ checks them against it):

- one YAML document, a mapping at the top, no aliases and no merge keys (``<<``);
- node names (``pendimpact_sim``, ``/rig1/pendimpact_sim``, or namespaces nested as
  mappings) lead to ``ros__parameters:``, a mapping; no value comes before it;
- a parameter has a name (not ``''``) and a value (not empty or null); parameters may
  nest as mappings (``absorber: {type: single}`` is ``absorber.type``);
- a list holds plain values of one type: ``[0, 0.1]`` mixes an integer and a double
  and is refused (write ``[0.0, 0.1]``), and a list of lists or of mappings is not a
  parameter;
- and rclpy's rule for the parameters it declares on every node (ROS_NODE_PARAMETERS):
  they are booleans (``use_sim_time: 1`` ends a node in a traceback).

One more than ROS: an empty file (or one of comments only) is refused, where ROS would
give no parameters and the programs would run on their defaults without a word.
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

from pendimpact_ros.core.errors import ConfigError
from pendimpact_ros.core.yaml_files import quote, read

#: The key under a node name that holds its parameters.
ROS_PARAMETERS = 'ros__parameters'

#: Parameters rclpy declares on every node, as booleans: a file may set them for any
#: node, and ``ros2 param dump`` writes them beside the node's own.
ROS_NODE_PARAMETERS = ('use_sim_time', 'start_type_description_service')

_TYPES = {bool: 'boolean', int: 'integer', float: 'double', str: 'string'}


def read_sections(path: Any) -> list[tuple[str, Mapping[str, Any]]]:
    """
    Read a parameter file; return its node sections as (node name, parameters).

    Node names are as ROS joins them, with a leading slash: ``/pendimpact_sim``,
    ``/rig1/pendimpact_sim``, ``/**``. Raises ConfigError, naming the file, for a file
    that cannot be read, passes a limit, is empty, or breaks a rule of ROS's parser.
    """
    document = read(path, 'parameter file', aliases=False)
    try:
        return ros_sections(document)
    except ConfigError as exc:
        raise ConfigError(f'{path}: {exc}') from None


def ros_sections(document: Any) -> list[tuple[str, Mapping[str, Any]]]:
    """Check a parsed parameter file against the rules of ROS; return its sections."""
    if document is None:
        raise ConfigError('the parameter file is empty: it has no `NODE: ros__parameters:` '
                          'section (to run on the defaults, give no file)')
    if not isinstance(document, Mapping):
        raise ConfigError('expected `NODE: ros__parameters: ...` at the top, got '
                          f'{_kind(document)} {quote(document)}')
    sections: list[tuple[str, Mapping[str, Any]]] = []
    _node_level(document, '', sections)
    return sections


def _node_level(mapping: Mapping[Any, Any], prefix: str,
                sections: list[tuple[str, Mapping[str, Any]]]) -> None:
    for key, value in mapping.items():
        if key == ROS_PARAMETERS:
            if not prefix:
                raise ConfigError(f'{ROS_PARAMETERS} needs a node name above it')
            if not isinstance(value, Mapping):
                raise ConfigError(f'{prefix}: {ROS_PARAMETERS} must be a mapping of '
                                  f'parameters (`{{}}` for none), got {quote(value)}')
            _check_parameters(value, f'{prefix}: ')
            for name in ROS_NODE_PARAMETERS:
                if name in value and not isinstance(value[name], bool):
                    raise ConfigError(f'{prefix}: {name} = {quote(value[name])} is invalid: '
                                      'allowed is true or false (rclpy declares it on every '
                                      'node)')
            sections.append((prefix, value))
            continue
        if not isinstance(key, str) or not key.strip('/'):
            raise ConfigError(f'{quote(key)} is not a node name')
        name = f'{prefix}/{key.strip("/")}'
        if not isinstance(value, Mapping):
            raise ConfigError(f'{name}: expected `{ROS_PARAMETERS}:` (or a namespace) under '
                              f'a node name, got {quote(value)}')
        _node_level(value, name, sections)


def _check_parameters(mapping: Mapping[Any, Any], where: str, prefix: str = '') -> None:
    for key, value in mapping.items():
        if key == '':
            under = f' (in {prefix[:-1]})' if prefix else ''
            raise ConfigError(f'{where}a parameter name is empty{under}')
        # ROS takes any plain key as a name: ~ and true are the names '~' and 'true'.
        name = prefix + ('~' if key is None else str(key).lower() if isinstance(
            key, bool) else str(key))
        if isinstance(value, Mapping):
            _check_parameters(value, where, name + '.')
        elif value is None:
            raise ConfigError(f'{where}{quote(name)} has no value')
        elif isinstance(value, list):
            _check_list(value, f'{where}{name}: ')


def _check_list(values: Sequence[Any], where: str) -> None:
    kinds: list[str] = []
    for value in values:
        kind = _TYPES.get(type(value))
        if kind is None:
            raise ConfigError(f'{where}a list parameter holds plain values only, got '
                              f'{_kind(value)} {quote(value)}')
        if kinds and kind != kinds[0]:
            hint = ''
            if {kind, kinds[0]} == {'integer', 'double'} and all(
                    _TYPES.get(type(v)) in ('integer', 'double') for v in values):
                hint = (': write every number with a decimal point, '
                        f'{quote([float(v) for v in values])}')
            raise ConfigError(f'{where}ROS 2 takes a list of one type, but {quote(values)} '
                              f'mixes {kinds[0]} and {kind}{hint}')
        kinds.append(kind)


def _kind(value: Any) -> str:
    if isinstance(value, list):
        return 'a list'
    if isinstance(value, Mapping):
        return 'a mapping'
    return 'the value'


def parameter_files(args: Sequence[str]) -> list[str]:
    """
    Return the ``--params-file`` paths among the ROS arguments of a command line.

    Raises ConfigError for a ``--params-file`` without a path after it.
    """
    files: list[str] = []
    inside = expect = False
    for arg in args:
        if expect:
            files.append(arg)
            expect = False
        elif arg == '--ros-args':
            inside = True
        elif arg == '--':
            inside = False
        elif inside and arg == '--params-file':
            expect = True
    if expect:
        raise ConfigError('--params-file needs the path of a parameter file after it')
    return files


def check_param_files(args: Sequence[str]) -> None:
    """
    Check the ``--params-file`` files of a command line before rclpy reads them.

    Raises ConfigError (one line, naming the file) for the first file that cannot be
    read, passes a limit of :mod:`~pendimpact_ros.core.yaml_files`, is empty, or breaks
    a rule of ROS's parser (see the module docstring).
    """
    for path in parameter_files(args):
        read_sections(path)

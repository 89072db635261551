"""
The node's ROS parameters: declared once with descriptors, validated, committed.

Every parameter of :data:`~pendimpact_ros.core.param_specs.SPECS` is declared by
:func:`declare_parameters` with a descriptor (description with unit and range,
``floating_point_range``, ``read_only`` for structural ones). A set then goes through
the three stages of :class:`ParameterGate`, rclpy's pre-set, on-set and post-set
callbacks: integers given for float parameters become floats (before rclpy's type
check refuses them); the candidate :class:`~pendimpact_ros.core.params.Params` is built
and the node asked whether it can take it now, and if not the set is refused with the
reason and nothing changes; an accepted set is committed, as a new frozen ``Params``,
to the node's queue, and the node's tick applies it. Every refusal of a set from outside
(the parameter services, ``ros2 param set``) is counted once, by kind
(:data:`REFUSAL_KINDS`): rclpy's own (an undeclared name, a read-only parameter, a wrong
type, a value outside the descriptor's range) as well as the validation's. A parameter
file's
``pendimpact_sim:`` section applies in any namespace (see :func:`declare_parameters`).
"""

from __future__ import annotations

import math
from typing import Any, Callable, Sequence, TypeVar

from pendimpact_ros.core.errors import ConfigError
# One reading of ROS's command line and node parameters, shared with the programs without ROS.
from pendimpact_ros.core.param_files import parameter_files, ROS_NODE_PARAMETERS  # noqa: F401
from pendimpact_ros.core.param_specs import check_declared, ParamSpec, SPEC_BY_NAME, SPECS
from pendimpact_ros.core.param_specs import unknown_name_message
from pendimpact_ros.core.params import NODE_NAME, Params, read_param_file
from rcl_interfaces.msg import (
    FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult)
from rclpy.exceptions import ParameterNotDeclaredException
from rclpy.node import Node
from rclpy.parameter import Parameter

_Result = TypeVar('_Result')

#: Why a parameter set was refused: rclpy's checks, in the order it makes them (the name
#: is not declared, the parameter is read-only, the value has another type, or lies
#: outside the descriptor's range), then the validation of the whole set; anything else
#: rclpy refuses (none of our descriptors has a step) is ``other``.
REFUSAL_KINDS = ('undeclared', 'read_only', 'type', 'range', 'validation', 'other')


def parameter_descriptor(spec: ParamSpec) -> ParameterDescriptor:
    """Return the ROS descriptor of one parameter: description, unit, range, read-only."""
    allowed = spec.allowed()
    descriptor = ParameterDescriptor(
        description=f'{spec.description} [{spec.unit}]; allowed: {allowed}',
        additional_constraints=allowed, read_only=spec.read_only)
    if spec.kind == 'float' and (spec.low is not None or spec.high is not None):
        # ROS ranges are closed; an open end (mass > 0) is refused by the validation.
        descriptor.floating_point_range = [FloatingPointRange(
            from_value=-math.inf if spec.low is None else float(spec.low),
            to_value=math.inf if spec.high is None else float(spec.high), step=0.0)]
    if spec.kind == 'int' and spec.low is not None and spec.high is not None:
        descriptor.integer_range = [IntegerRange(
            from_value=int(spec.low), to_value=int(spec.high), step=0)]
    return descriptor


def ros_value(spec: ParamSpec, value: Any) -> Any:
    """Return a parameter value in the Python type rclpy declares it with."""
    if spec.kind == 'float[]':
        return [float(v) for v in value]
    if spec.kind == 'float':
        return float(value)
    return value


def python_value(value: Any) -> Any:
    """Return an rclpy parameter value as plain Python (arrays as lists)."""
    if isinstance(value, (str, bytes)) or not hasattr(value, '__len__'):
        return value
    return list(value)


def as_declared_type(parameter: Parameter) -> Parameter:
    """Turn an integer (array) given for a float (array) parameter into a float one."""
    spec = SPEC_BY_NAME.get(parameter.name)
    if spec is None:
        return parameter
    if spec.kind == 'float' and parameter.type_ == Parameter.Type.INTEGER:
        return Parameter(parameter.name, Parameter.Type.DOUBLE, float(parameter.value))
    if spec.kind == 'float[]' and parameter.type_ == Parameter.Type.INTEGER_ARRAY:
        return Parameter(parameter.name, Parameter.Type.DOUBLE_ARRAY,
                         [float(v) for v in parameter.value])
    return parameter


def own_section(path: str) -> tuple[dict[str, Any], list[str]]:
    """
    Read the ``pendimpact_sim:`` sections of a ROS 2 parameter file.

    Returns the values of the parameters of SPECS, by dotted name, each checked and
    converted by its spec (ConfigError if one is invalid), and the other names found
    there (except the ones rclpy declares on every node). Other sections, the ``/**``
    wildcard included, are for ROS to apply.
    """
    unknown: list[str] = []
    raw = read_param_file(path, wildcard=False, unknown=unknown)
    values: dict[str, Any] = {}
    for name, value in raw.items():
        try:
            values[name] = SPEC_BY_NAME[name].check(value)
        except ConfigError as exc:
            raise ConfigError(f'{path}: {exc}') from None
    return values, [name for name in unknown if name not in ROS_NODE_PARAMETERS]


def excitation_parameters(amplitude: float, frequency: float) -> list[Parameter]:
    """Return the parameter set of an excitation: amplitude [N], frequency [rad/s]."""
    return [Parameter('excitation.amplitude', Parameter.Type.DOUBLE, amplitude),
            Parameter('excitation.frequency', Parameter.Type.DOUBLE, frequency)]


def declare_parameters(node: Node, param_files: Sequence[str]) -> Params:
    """
    Declare every parameter of SPECS on ``node`` with its descriptor; return them validated.

    rclpy refuses a parameter file's ``mass: 1`` for a float parameter (its type check
    happens at declaration, before any callback). So each parameter is first declared
    without a type, only to read what the file and ``-p`` gave, then declared for good
    with the validated value in its declared type.

    ROS applies a file's ``pendimpact_sim:`` section only to the node /pendimpact_sim, so
    in a namespace (``-r __ns:=/rig1``) the shipped files would silently not apply. The
    node reads that section of the ``param_files`` itself, as the programs without ROS
    do, and takes it as the defaults: whatever ROS applies (a section for the full name
    or a wildcard, ``-p``) still wins. Raises ConfigError if a value is invalid.
    """
    defaults: dict[str, Any] = {}
    for path in param_files:
        values, unknown = own_section(path)
        defaults.update(values)
        for name in unknown:
            node.get_logger().warning(unknown_name_message(name, f'{path}: ') + '; ignored')
        if values and node.get_namespace() != '/':
            node.get_logger().debug(
                f'{path}: its {NODE_NAME} section applies in namespace '
                f'{node.get_namespace()} too')
    given: dict[str, Any] = {}
    for spec in SPECS:
        default = defaults.get(spec.name, spec.default)
        declared = node.declare_parameter(spec.name, ros_value(spec, default),
                                          ParameterDescriptor(dynamic_typing=True))
        given[spec.name] = python_value(declared.value)
        node.undeclare_parameter(spec.name)
    params = Params(given)
    for spec in SPECS:
        node.declare_parameter(spec.name, ros_value(spec, params[spec.name]),
                               parameter_descriptor(spec), ignore_override=True)
    return params


class ParameterGate:
    """
    What a parameter set goes through on ``node``: coerce, validate, commit.

    Parameters
    ----------
    node
        The node whose parameters were declared by :func:`declare_parameters`.
    accepted
        The parameters it declared them with.
    check
        Raises ConfigError if the node cannot take a candidate set now; changes nothing.
    commit
        Takes every accepted set, as the complete new parameters (to queue it for the
        tick; ``ros2 param get`` shows it from now on).

    """

    def __init__(self, node: Node, accepted: Params, *, check: Callable[[Params], None],
                 commit: Callable[[Params], None]) -> None:
        self._node = node
        self._check = check
        self._commit = commit
        #: The last accepted set: in force, or queued to be.
        self.accepted = accepted
        #: Sets from outside refused, by kind (REFUSAL_KINDS); the node's own sets (the
        #: excitation topic's) are not counted here but as refused commands.
        self.refused = dict.fromkeys(REFUSAL_KINDS, 0)
        self._validation_refused = False
        node.add_pre_set_parameters_callback(self._on_pre_set)
        node.add_on_set_parameters_callback(self._on_set)
        node.add_post_set_parameters_callback(self._on_post_set)

    def candidate(self, parameters: Sequence[Parameter]) -> Params:
        """Return the accepted set with ``parameters`` applied; ConfigError if not allowed."""
        # rclpy lets a parameter named '' through its undeclared-name check.
        check_declared(p.name for p in parameters)
        changes = {p.name: python_value(p.value) for p in parameters
                   if p.name in SPEC_BY_NAME}
        candidate = self.accepted.with_overrides(changes)
        self._check(candidate)
        return candidate

    def put_back(self, params: Params) -> None:
        """Declare ``params`` again, after the node could not apply what was accepted."""
        changed = [s for s in SPECS if params[s.name] != self.accepted[s.name]]
        self.accepted = params
        # rclpy's own method: the node's own set, not one from outside to count.
        Node.set_parameters(self._node, [Parameter(s.name, value=ros_value(s, params[s.name]))
                                         for s in changed])

    def counted(self, parameters: Sequence[Parameter],
                set_atomically: Callable[[], _Result]) -> _Result:
        """
        Return what ``set_atomically`` (the set of ``parameters``) returns; count a refusal.

        For the sets from outside: the node's ``set_parameters_atomically`` passes rclpy's
        through here. A refusal by the validation is known from the on-set stage; any
        other comes from rclpy's checks, before it, and is told apart by the descriptors.
        """
        self._validation_refused = False
        try:
            result = set_atomically()
        except ParameterNotDeclaredException:
            self.refused['undeclared'] += 1
            raise
        if not getattr(result, 'successful', True):
            kind = 'validation' if self._validation_refused else self._rclpy_refusal(parameters)
            self.refused[kind] += 1
        return result

    def _rclpy_refusal(self, parameters: Sequence[Parameter]) -> str:
        # rclpy checks each parameter in turn: read-only, then type, then range.
        for parameter in (as_declared_type(p) for p in parameters):
            if not self._node.has_parameter(parameter.name):
                return 'undeclared'
            descriptor = self._node.describe_parameter(parameter.name)
            if descriptor.read_only:
                return 'read_only'
            if parameter.type_ != self._node.get_parameter(parameter.name).type_:
                return 'type'
            for span in descriptor.floating_point_range:
                if not span.from_value <= parameter.value <= span.to_value:
                    return 'range'
        return 'other'

    def _on_pre_set(self, parameters: list[Parameter]) -> list[Parameter]:
        # Runs before rclpy's type check, which would refuse `2` for a double.
        return [as_declared_type(p) for p in parameters]

    def _on_set(self, parameters: list[Parameter]) -> SetParametersResult:
        # Validation only; nothing changes here.
        try:
            self.candidate(parameters)
        except ConfigError as exc:
            self._validation_refused = True
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _on_post_set(self, parameters: list[Parameter]) -> None:
        # The set is accepted (and `ros2 param get` shows it); the tick applies it.
        self.accepted = self.candidate(parameters)
        self._commit(self.accepted)

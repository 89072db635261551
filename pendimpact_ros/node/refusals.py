"""
The answer to a parameter set that names no parameter of the node: the nearest name.

rclpy refuses a set naming a parameter that was never declared by raising
ParameterNotDeclaredException before any callback of the node runs, and its parameter
service turns that into the reason ``Invalid access to undeclared parameter(s): []``:
the names are lost on the way (a generator spent before it is listed), and the user of
``ros2 param set`` learns nothing. The node answers such a set itself, with this reason,
as parameter files and ``--set`` do.
"""

from __future__ import annotations

import difflib
from typing import Sequence

from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter


def undeclared_refusal(node: Node, parameters: Sequence[Parameter]) -> SetParametersResult:
    """Refuse ``parameters``, saying which names ``node`` lacks and the nearest it has."""
    unknown = [p.name for p in parameters if not node.has_parameter(p.name)]
    return SetParametersResult(successful=False, reason='; '.join(
        unknown_parameter_reason(node, name) for name in unknown or ['']))


def unknown_parameter_reason(node: Node, name: str) -> str:
    """Say that ``name`` is no parameter of ``node``, naming the nearest one that is."""
    declared = list(node.get_parameters_by_prefix(''))
    close = difflib.get_close_matches(name, declared, n=1, cutoff=0.6)
    if not close:
        # A misspelt section usually keeps its leaf name.
        leaf = name.rsplit('.', 1)[-1]
        close = [n for n in declared if n.rsplit('.', 1)[-1] == leaf][:1]
    hint = f'; did you mean {close[0]!r}?' if close else ''
    return f'{node.get_fully_qualified_name()} has no parameter {name!r}{hint}'

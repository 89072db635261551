"""
Values between the Foxglove app and the node's ROS interface.

The app speaks JSON (parameter values, service requests, published messages); the node
speaks ROS messages. These conversions are what ``ros2 param set``, ``ros2 service call``
and ``ros2 topic pub`` do from the command line, so what the app sends meets the node's
checks exactly as theirs does. No SDK and no node here: they are tested alone.
"""

from __future__ import annotations

from typing import Any

from rcl_interfaces.msg import ParameterType, ParameterValue


def ros2msg_text(message_type: Any) -> str:
    """Return the ``ros2msg`` text of a service request or response of plain fields."""
    fields = message_type.get_fields_and_field_types()
    return ''.join(f'{kind} {name}\n' for name, kind in fields.items())


def foxglove_value(value: Any) -> Any:
    """Return a parameter value as the SDK takes it (tuples as lists)."""
    return list(value) if isinstance(value, (tuple, list)) else value


def parameter_value(value: Any, *, float_hint: bool = False) -> ParameterValue:
    """
    Return an app's parameter value as the ROS message ``ros2 param set`` would send.

    The type is the value's own (a whole number is an integer unless the app marked it a
    float), so a wrong type meets rclpy's type check as it would from the command line.
    """
    if isinstance(value, bool):
        return ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=value)
    if isinstance(value, int) and not float_hint:
        return ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=value)
    if isinstance(value, (int, float)):
        return ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=float(value))
    if isinstance(value, str):
        return ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value)
    if isinstance(value, (list, tuple)):
        items = list(value)
        if items and all(isinstance(v, bool) for v in items):
            return ParameterValue(type=ParameterType.PARAMETER_BOOL_ARRAY, bool_array_value=items)
        if items and all(isinstance(v, str) for v in items):
            return ParameterValue(type=ParameterType.PARAMETER_STRING_ARRAY,
                                  string_array_value=items)
        if all(isinstance(v, int) and not isinstance(v, bool) for v in items) and not float_hint:
            return ParameterValue(type=ParameterType.PARAMETER_INTEGER_ARRAY,
                                  integer_array_value=items)
        if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in items):
            return ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY,
                                  double_array_value=[float(v) for v in items])
    raise ValueError(f'{value!r} is not a parameter value ROS has a type for')


def fill_message(message: Any, fields: Any, path: str = '') -> Any:
    """Set the fields of an rclpy ``message`` from a JSON object; ValueError names a bad one."""
    if not isinstance(fields, dict):
        raise ValueError(f'{path or "the message"} must be a JSON object')
    known = message.get_fields_and_field_types()
    for name, value in fields.items():
        where = f'{path}.{name}' if path else name
        if name not in known:
            raise ValueError(f'{type(message).__name__} has no field {where!r}')
        current = getattr(message, name)
        try:
            if hasattr(current, 'get_fields_and_field_types'):
                fill_message(current, value, where)
            else:
                setattr(message, name, value)
        except (TypeError, AssertionError) as exc:
            raise ValueError(f'{where}: {exc}') from None
    return message


def std_srv(kind: str) -> Any:
    """Return the std_srvs service type named ``kind`` (Trigger, SetBool)."""
    from std_srvs import srv

    return getattr(srv, kind)


def command_type(name: str) -> Any:
    """Return the message type of the command topic ``name`` the app may publish on."""
    if name == 'excitation':
        from std_msgs.msg import Float64MultiArray

        return Float64MultiArray
    from geometry_msgs.msg import WrenchStamped

    return WrenchStamped

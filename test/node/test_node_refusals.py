"""
Parameter sets the installed ``sim`` refuses, asked over DDS from this process.

rclpy refuses a set naming an undeclared parameter before any callback of the node,
and its service answers ``Invalid access to undeclared parameter(s): []``; the node
answers with the nearest name instead, and counts every refused set in /diagnostics,
those refused by rclpy's own checks too.
"""

from __future__ import annotations

import os
from pathlib import Path
import signal
import time

from diagnostic_msgs.msg import DiagnosticArray
from helpers.node_process import double, NODE, Observer, start_sim
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import SetParametersAtomically

NAMESPACE = f'/test_node_refusals_{os.getpid()}'


def refused_sets(observer: Observer, diagnostics: list[tuple[int, DiagnosticArray]],
                 after_ns: int) -> int:
    """Return refused_parameter_sets of the first status of the node after ``after_ns``."""
    def found() -> dict[str, str] | None:
        for t, message in diagnostics:
            for status in message.status:
                if t > after_ns and status.hardware_id == f'{NAMESPACE}/{NODE}':
                    return {v.key: v.value for v in status.values}
        return None

    observer.spin_until(lambda: found() is not None, timeout=30.0)
    values = found()
    assert values is not None
    return int(values['refused_parameter_sets'])


def test_a_misspelt_name_gets_the_nearest_and_every_refusal_counts(tmp_path: Path) -> None:
    process = start_sim(tmp_path / 'sim.log', NAMESPACE)
    observer = Observer(NAMESPACE)
    try:
        diagnostics = observer.record(DiagnosticArray, '/diagnostics')
        before = refused_sets(observer, diagnostics, 0)
        # What `ros2 param set /NS/pendimpact_sim absorber.restitutoin 0.5` sends.
        result = observer.set_parameter('absorber.restitutoin', double(0.5))
        assert not result.successful
        assert result.reason == (f"{NAMESPACE}/{NODE} has no parameter 'absorber.restitutoin';"
                                 " did you mean 'absorber.restitution'?")
        # Atomically, with one good name: refused whole, the bad name said.
        request = SetParametersAtomically.Request(parameters=[
            ParameterMsg(name='absorber.restitution', value=double(0.5)),
            ParameterMsg(name='structure.mas', value=double(2.0))])
        reply = observer.call(SetParametersAtomically, f'{NODE}/set_parameters_atomically',
                              request)
        assert not reply.result.successful and "'structure.mass'" in reply.result.reason
        assert observer.get_parameter('absorber.restitution').double_value == 0.6
        # Refused by rclpy's read-only check, before the node's validation.
        result = observer.set_parameter('absorber.type', ParameterValue(
            type=ParameterType.PARAMETER_STRING, string_value='double'))
        assert not result.successful
        # Accepted: not counted.
        assert observer.set_parameter('absorber.restitution', double(0.7)).successful
        assert refused_sets(observer, diagnostics, time.monotonic_ns()) == before + 3
    finally:
        observer.close()
        process.send_signal(signal.SIGINT)
        assert process.wait(timeout=30) == 0

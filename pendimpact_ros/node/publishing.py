"""
What the node publishes: the state, impacts, /clock, /diagnostics, latched topics, calls.

:class:`Publishers` holds every publisher of the node and the messages it fills in place,
so that the tick (the only user of a publisher, see ``sim_node``) hands it core records
and simulated times and never builds a message itself. What is published also goes to
the sinks (:class:`~pendimpact_ros.sinks.fanout.SinkFanout`), so that a log holds what a
subscriber saw.

The publishers are created without the default QoS-event handlers: each one adds two
entities to every wait of the executor, which at 1000 ticks a second costs more than the
publishing. (An incompatible subscriber still gets rclpy's warning on its own side; the
node's subscriptions keep theirs.)
"""

from __future__ import annotations

import math
import time
from typing import Any, Callable, Sequence

from diagnostic_msgs.msg import DiagnosticArray
from pendimpact_ros.core.params import Params
from pendimpact_ros.core.records import Output
from pendimpact_ros.core.topics import SERVICE_EVENT_TOPICS
from pendimpact_ros.node import messages as rm
from pendimpact_ros.node import qos
from pendimpact_ros.node.diagnostics import DIAGNOSTICS_PERIOD
from pendimpact_ros.node.tf_publisher import TfPublisher
from pendimpact_ros.sinks.fanout import SinkFanout
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.node import Node
from rclpy.service import Service
from rclpy.service_introspection import ServiceIntrospectionState
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64MultiArray, String


class Publishers:
    """
    The node's publishers, and the sending of each kind of message on them.

    Parameters
    ----------
    node
        The node the publishers belong to.
    params
        The parameters at the start (the absorber type fixes the state messages).
    sinks
        Where every output and every /diagnostics array goes as well.

    Attributes
    ----------
    impacts
        Impacts published since the start (a counter of /diagnostics).
    tf
        The /tf publisher, once :meth:`announce` has made it.

    """

    def __init__(self, node: Node, params: Params, sinks: SinkFanout) -> None:
        quiet = PublisherEventCallbacks(use_default_callbacks=False)
        self._node = node
        self._sinks = sinks
        self.joints = node.create_publisher(JointState, 'joint_states', qos.STATE,
                                            event_callbacks=quiet)
        self._accel = node.create_publisher(Imu, 'main_mass/accel', qos.STATE,
                                            event_callbacks=quiet)
        self._impacts = node.create_publisher(Float64MultiArray, 'impacts', qos.IMPACTS,
                                              event_callbacks=quiet)
        self._fields = node.create_publisher(String, 'impacts/fields', qos.LATCHED,
                                             event_callbacks=quiet)
        self._urdf = node.create_publisher(String, 'robot_description', qos.LATCHED,
                                           event_callbacks=quiet)
        self._clock = node.create_publisher(ClockMsg, '/clock', qos.CLOCK,
                                            event_callbacks=quiet)
        self._diag = node.create_publisher(DiagnosticArray, '/diagnostics',
                                           qos.DIAGNOSTICS, event_callbacks=quiet)
        self._state = rm.StateMessages(params.absorber_type)
        self._clock_msg = ClockMsg()
        self._clock_published = -math.inf
        self._clock_wall = -math.inf
        self.impacts = 0
        self.tf: TfPublisher | None = None
        self._calls = dict.fromkeys(SERVICE_EVENT_TOPICS, 0)

    def announce(self, description: str, params: Params, t: float,
                 info: Callable[[str], None]) -> TfPublisher:
        """
        Publish the latched topics and make the /tf publisher; return it.

        Called once the subscriptions exist, since the URDF names their topics as
        resolved. ``info`` says that /tf is missing: info, not a warning, since a pip
        install has no tf2_msgs and the rest works as usual.
        """
        self._fields.publish(rm.impact_fields_message())
        self.urdf(description)
        self.tf = TfPublisher(self._node, params, info, t=t)
        return self.tf

    def urdf(self, description: str) -> None:
        """Publish the URDF on robot_description (latched)."""
        self._urdf.publish(String(data=description))

    def output(self, output: Output, params: Params, episode: int) -> None:
        """Publish the samples (on /tf too) and impacts of an output; hand it to the sinks."""
        rows = output.samples.data.tolist()
        if rows:
            # Bound once: this loop runs for every sample, up to thousands a second.
            fill = self._state.fill
            joints, accel = self._state.joint_state, self._state.imu
            pub_joints, pub_accel = self.joints.publish, self._accel.publish
            for row in rows:
                fill(row)
                pub_joints(joints)
                pub_accel(accel)
            assert self.tf is not None
            self.tf.publish(output.samples, params)
        if len(output.impacts):
            self.impacts += len(output.impacts)
            for event in output.impacts:
                self._impacts.publish(rm.impact_message(event))
        self._sinks.output(output, params, episode)

    def clock(self, t: float, params: Params) -> None:
        """Publish /clock at simulated time ``t`` if ``sim.publish_clock`` asks for it."""
        if not params['sim.publish_clock']:
            return
        wall = time.monotonic()
        # While time stands still (paused, failed), once a second for late subscribers.
        if t == self._clock_published and wall - self._clock_wall < DIAGNOSTICS_PERIOD:
            return
        rm.set_stamp(self._clock_msg.clock, t)
        self._clock.publish(self._clock_msg)
        self._clock_published = t
        self._clock_wall = wall

    def diagnostics(self, array: DiagnosticArray, t: float) -> None:
        """Publish ``array`` on /diagnostics and hand it to the sinks, at simulated ``t``."""
        self._diag.publish(array)
        self._sinks.published('/diagnostics', array, t)

    def introspect(self, services: Sequence[Service], mode: str) -> None:
        """Have rclpy publish the calls of ``services`` as ``services.introspection`` says."""
        if mode == 'off':
            return
        state = getattr(ServiceIntrospectionState, mode.upper())
        for service, name in zip(services, SERVICE_EVENT_TOPICS.values()):
            service.configure_introspection(self._node.get_clock(), qos.PROFILES[name], state)

    def served(self, name: str, srv_type: Any, request: Any, response: Any,
               t: float) -> None:
        """Hand the sinks the events of a call of service ``name`` answered at ``t``."""
        # What introspection publishes, for the sinks (a log holds every call in full).
        self._calls[name] += 1
        for event in rm.service_events(srv_type, request, response, t, self._calls[name]):
            self._sinks.published(SERVICE_EVENT_TOPICS[name], event, t)

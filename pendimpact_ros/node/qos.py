"""
The QoS profiles of the node's topics (docs/node.md), in one place.

The node, the tests and anything that records or replays the topics (the MCAP
recorder writes the profiles into its channel metadata) take them from here, so a
publisher and its readers cannot drift apart. Relative names resolve in the node's
namespace (``-r __ns:=/rig1``); ``/clock`` and ``/diagnostics`` are global.
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy


def reliable(depth: int, *, latched: bool = False) -> QoSProfile:
    """
    Return a reliable keep-last profile.

    ``latched`` makes it transient local, so that a subscriber that joins later still
    receives the last message (the URDF and the impact field list are sent once).
    """
    durability = DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE, durability=durability)


#: joint_states and main_mass/accel: the state at every sample.
STATE = reliable(10)
#: impacts: one message per impact; impacts can come in bursts (a Zeno sequence that ends
#: in contact), hence the deeper queue.
IMPACTS = reliable(100)
#: impacts/fields and robot_description: published once, kept for late subscribers.
LATCHED = reliable(1, latched=True)
#: /clock: only the newest time matters.  rclpy's time source subscribes best effort,
#: which a reliable publisher serves.
CLOCK = reliable(1)
#: /diagnostics, at 1 Hz.
DIAGNOSTICS = reliable(10)
#: excitation and external_force, the commands the node receives.
COMMANDS = reliable(10)

#: Every topic of docs/node.md and its profile.
PROFILES: dict[str, QoSProfile] = {
    'joint_states': STATE,
    'main_mass/accel': STATE,
    'impacts': IMPACTS,
    'impacts/fields': LATCHED,
    'robot_description': LATCHED,
    '/clock': CLOCK,
    '/diagnostics': DIAGNOSTICS,
    'excitation': COMMANDS,
    'external_force': COMMANDS,
}

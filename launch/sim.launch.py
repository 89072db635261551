"""
Launch one rig: the sim node, and robot_state_publisher and RViz if asked for.

    ros2 launch pendimpact_ros sim.launch.py
    ros2 launch pendimpact_ros sim.launch.py namespace:=rig1 \
        params_file:=/path/to/my_rig.yaml real_time_factor:=5 rviz:=true

Every argument and what it sets: ``ros2 launch pendimpact_ros sim.launch.py --show-args``
and docs/ros-integration.md. The decisions (which parameter an argument sets, when
robot_state_publisher starts, the frame prefix) are pendimpact_ros.node.launch_plan's,
which the tests run without launch; this file only turns its processes into Nodes
(rig_actions.py, beside it).
"""

import os
import sys

from launch import LaunchDescription
from launch.actions import OpaqueFunction
from launch.substitutions import LaunchConfiguration
from pendimpact_ros.node import launch_plan

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import rig_actions  # noqa: E402, I100


def _start(context):
    args = {a.name: LaunchConfiguration(a.name).perform(context)
            for a in launch_plan.SIM_ARGUMENTS}
    return [rig_actions.node_action(p) for p in launch_plan.sim(args, **rig_actions.installed())]


def generate_launch_description():
    """Return the launch description: the arguments, then the rig they describe."""
    return LaunchDescription([*rig_actions.declare(launch_plan.SIM_ARGUMENTS),
                              OpaqueFunction(function=_start)])

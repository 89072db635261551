"""
Launch two rigs side by side: /rig1 and /rig2, each with its own frame prefix.

    ros2 launch pendimpact_ros two_rigs.launch.py
    ros2 launch pendimpact_ros two_rigs.launch.py robot_state_publisher:=true \
        rig2_params_file:=/path/to/other.yaml record_dir:=/tmp/logs

Each rig is the node pendimpact_sim in its namespace (topics /rig1/joint_states, ...,
services /rig1/pendimpact_sim/reset, ...), its tf frames prefixed rig1/ and rig2/ so
that both share one /tf tree; /clock is global, so only rig1 publishes it. What starts
is pendimpact_ros.node.launch_plan.two_rigs (docs/ros-integration.md); the Nodes are made
by rig_actions.py, beside this file.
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
            for a in launch_plan.TWO_RIG_ARGUMENTS}
    return [rig_actions.node_action(p)
            for p in launch_plan.two_rigs(args, **rig_actions.installed())]


def generate_launch_description():
    """Return the launch description: the shared arguments, then both rigs."""
    return LaunchDescription([*rig_actions.declare(launch_plan.TWO_RIG_ARGUMENTS),
                              OpaqueFunction(function=_start)])

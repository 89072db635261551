"""
Launch the sim node on a parameter file, optionally in a namespace.

    ros2 launch pendimpact_ros sim.launch.py
    ros2 launch pendimpact_ros sim.launch.py namespace:=rig1 \
        params_file:=/path/to/my_rig.yaml

``params_file`` defaults to the installed config/paper_single.yaml. Needs a ROS 2
installation with launch_ros (not part of the pip path, which has no launch).
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    """Return the launch description: one pendimpact_sim node."""
    config = os.path.join(get_package_share_directory('pendimpact_ros'), 'config',
                          'paper_single.yaml')
    return LaunchDescription([
        DeclareLaunchArgument(
            'params_file', default_value=config,
            description='ROS 2 parameter file with a pendimpact_sim: section'),
        DeclareLaunchArgument(
            'namespace', default_value='',
            description='namespace of the node and its relative topics (several rigs)'),
        Node(
            package='pendimpact_ros', executable='sim', name='pendimpact_sim',
            namespace=LaunchConfiguration('namespace'),
            parameters=[LaunchConfiguration('params_file')],
            output='screen', emulate_tty=True),
    ])

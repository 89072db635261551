"""
Launch the rig under ros2_control: the sim node, a controller manager, its controllers.

    ros2 launch pendimpact_ros ros2_control.launch.py
    ros2 launch pendimpact_ros ros2_control.launch.py lockstep:=true

The rig runs in namespace ``rig``: its joint_states stays apart from the
joint_state_broadcaster's /joint_states, and the URDF's ``<ros2_control>`` block names
/rig/joint_commands and /rig/joint_states for the topic-based hardware interface. The
controller manager reads that URDF from /rig/robot_description and its controllers from
the installed config/ros2_control/controllers.yaml. Needs a ROS 2 Jazzy installation with
ros2_control, ros2_controllers and topic_based_hardware_interfaces (docs/ros2_control.md).
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

#: The rig's namespace.
NAMESPACE = 'rig'


def generate_launch_description():
    """Return the launch description: the rig, ros2_control_node and the spawner."""
    share = get_package_share_directory('pendimpact_ros')
    config = os.path.join(share, 'config', 'paper_single.yaml')
    controllers = os.path.join(share, 'config', 'ros2_control', 'controllers.yaml')
    return LaunchDescription([
        DeclareLaunchArgument(
            'params_file', default_value=config,
            description='ROS 2 parameter file with a pendimpact_sim: section'),
        DeclareLaunchArgument(
            'lockstep', default_value='false',
            description='true: each command of the controller manager advances one period'),
        Node(
            package='pendimpact_ros', executable='sim', name='pendimpact_sim',
            namespace=NAMESPACE,
            parameters=[LaunchConfiguration('params_file'),
                        {'sim.lockstep': LaunchConfiguration('lockstep')}],
            output='screen', emulate_tty=True),
        Node(
            package='controller_manager', executable='ros2_control_node',
            parameters=[controllers],
            remappings=[('/robot_description', f'/{NAMESPACE}/robot_description')],
            output='screen', emulate_tty=True),
        Node(
            package='controller_manager', executable='spawner',
            arguments=['joint_state_broadcaster', 'effort_controller'],
            output='screen'),
    ])

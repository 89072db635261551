"""
What both launch files share: launch_plan's processes as launch_ros Nodes, its arguments.

Not a launch file itself (``ros2 launch`` lists only ``*.launch.py``); sim.launch.py and
two_rigs.launch.py import it from beside them.
"""

import os
import tempfile

from ament_index_python.packages import get_package_prefix, get_package_share_directory
from launch.actions import DeclareLaunchArgument
from launch.substitutions import Command
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
from pendimpact_ros.node import launch_plan

PACKAGE = 'pendimpact_ros'


def node_action(process, folder=None):
    """Return the launch_ros Node that starts a launch_plan.Process (files in ``folder``)."""
    folder = folder or tempfile.mkdtemp(prefix='pendimpact_launch_')
    parameters = launch_plan.parameter_files(process, folder)
    if process.urdf_command is not None:
        # robot_state_publisher takes the URDF as a parameter: the urdf program's output.
        parameters.append({'robot_description': ParameterValue(
            Command(launch_plan.command_text(process.urdf_command)), value_type=str)})
    return Node(package=process.package, executable=process.executable, name=process.name,
                namespace=process.namespace, parameters=parameters,
                arguments=list(process.arguments), ros_arguments=list(process.ros_arguments),
                output='screen', emulate_tty=True)


def installed():
    """Return the package's share and lib folders."""
    return {'share': get_package_share_directory(PACKAGE),
            'lib': os.path.join(get_package_prefix(PACKAGE), 'lib', PACKAGE)}


def declare(arguments):
    """Return the DeclareLaunchArgument of each launch_plan.Argument."""
    return [DeclareLaunchArgument(a.name, default_value=a.default, description=a.description,
                                  **({'choices': list(a.choices)} if a.choices else {}))
            for a in arguments]

<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>pendimpact_ros</name>
  <!-- The one place the version is written: setup.py and pendimpact_ros.__version__ read it. -->
  <version>0.1.0</version>
  <description>
    Simulator of a pendulum-type impact vibration absorber: a structure under harmonic force
    with a pendulum (or a free impactor) striking stops, as a ROS 2 node and offline tools.
  </description>
  <!-- catkin_pkg checks this address against its own pattern; one it rejects makes colcon
       quietly build the package as plain Python, and then `ros2 run` cannot find it. -->
  <maintainer email="pendimpact@example.com">pendimpact_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <!-- /tf and /tf_static (node/tf_publisher.py; without it the node publishes no /tf). -->
  <exec_depend>tf2_msgs</exec_depend>
  <!-- What the launch files use (launch/*.launch.py, launch/rig_actions.py). -->
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>robot_state_publisher</exec_depend>
  <exec_depend>rviz2</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>

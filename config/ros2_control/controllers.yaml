# The controller manager for the pendimpact rig through ros2_control's topic interface
# (the URDF on robot_description names joint_state_topic_hardware_interface/
# JointStateTopicSystem and the rig's topics). docs/ros2_control.md shows the launch:
#   ros2 launch pendimpact_ros ros2_control.launch.py
# Not a parameter file of the rig: it has no pendimpact_sim section.
controller_manager:
  ros__parameters:
    update_rate: 100            # Hz: one command per update (one step each in lockstep)
    use_sim_time: true          # stamps in simulated time, as the rig checks them (/clock)
    joint_state_broadcaster:
      type: joint_state_broadcaster/JointStateBroadcaster
    effort_controller:
      type: effort_controllers/JointGroupEffortController

joint_state_broadcaster:
  ros__parameters:
    use_sim_time: true

effort_controller:
  ros__parameters:
    use_sim_time: true
    joints:
      - main_mass_joint         # force-driven: effort [N] on the main mass

<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>apc_rl</name>
  <version>0.1.0</version>
  <description>
    Adaptive Policy Composition (APC) for ROS 2 robots: flow priors pre-trained from rosbag2
    demonstrations, SAC actors in each prior's latent space, a learning-free arbitrator, online
    learning. The node (apc run) speaks DDS itself through ros2-client; the messages in msg/ are
    its diagnostics (ActorSelection, TrainingStatus) and the simulator's step feedback.
  </description>
  <maintainer email="apc_rl@users.noreply.github.com">apc_rl maintainers</maintainer>
  <license>MIT OR Apache-2.0</license>

  <buildtool_depend>rosidl_default_generators</buildtool_depend>
  <exec_depend>rosidl_default_runtime</exec_depend>
  <member_of_group>rosidl_interface_packages</member_of_group>

  <depend>builtin_interfaces</depend>
  <depend>std_msgs</depend>
  <depend>sensor_msgs</depend>
  <depend>geometry_msgs</depend>
  <depend>nav_msgs</depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_cargo</build_type>
    <!-- interfaces: msg/StepFeedback.msg msg/ActorSelection.msg msg/TrainingStatus.msg -->
  </export>
</package>

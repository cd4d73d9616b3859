<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>apc_rl</name>
  <version>0.1.0</version>
  <description>
    Adaptive Policy Composition (APC) for ROS 2 robots: flow priors pre-trained from rosbag2
    demonstrations, SAC actors in each prior's latent space, a learning-free arbitrator, online
    learning. The package generates apc_rl's interfaces (msg/: StepFeedback, ActorSelection,
    TrainingStatus, and the fleet's Transition, PolicySnapshot, LearnerStatus) and builds the Rust node `apc` with cargo (CMakeLists.txt says how).
  </description>
  <maintainer email="apc_rl@users.noreply.github.com">apc_rl maintainers</maintainer>
  <license>MIT OR Apache-2.0</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>

  <depend>builtin_interfaces</depend>
  <depend>std_msgs</depend>

  <exec_depend>rosidl_default_runtime</exec_depend>
  <!-- the node's other message types, which it speaks itself through ros2-client -->
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>

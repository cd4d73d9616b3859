# apc_rl as a ROS 2 package (ament_cmake), for colcon in a ROS workspace and for `make ros`.
#
# One package, as turtlesim is: it generates apc_rl's interfaces (msg/*.msg, so the wire type
# names stay apc_rl/msg/StepFeedback, ... and the shipped bags need no re-recording) and, unless
# APC_RL_BUILD_NODE is OFF, builds the Rust node `apc` with cargo and installs it where
# `ros2 run apc_rl apc` and launch_ros's Node(package="apc_rl", executable="apc") look.
# The node itself never needs this: it speaks DDS through ros2-client with no ROS install.
cmake_minimum_required(VERSION 3.16)
project(apc_rl)

option(APC_RL_BUILD_NODE "Build the Rust node (apc) with cargo and install it" ON)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  msg/StepFeedback.msg
  msg/ActorSelection.msg
  msg/TrainingStatus.msg
  msg/Transition.msg
  msg/PolicySnapshot.msg
  msg/LearnerStatus.msg
  DEPENDENCIES builtin_interfaces std_msgs
)

if(APC_RL_BUILD_NODE)
  find_program(CARGO cargo REQUIRED)
  set(APC_RL_CARGO_TARGET ${CMAKE_CURRENT_BINARY_DIR}/cargo)
  add_custom_target(apc_node ALL
    COMMAND ${CARGO} build --release --locked --bin apc --target-dir ${APC_RL_CARGO_TARGET}
    WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}
    COMMENT "cargo build --release --bin apc"
    USES_TERMINAL)
  install(PROGRAMS ${APC_RL_CARGO_TARGET}/release/apc DESTINATION lib/${PROJECT_NAME})
  install(DIRECTORY config launch robots DESTINATION share/${PROJECT_NAME})
endif()

ament_export_dependencies(rosidl_default_runtime)
ament_package()

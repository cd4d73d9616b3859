"""ROS 2 launch file (Jazzy): the PointMaze bridge (on rclpy) and the apc node, started by
launch_ros's Node() with the config as its params file.

    colcon build --packages-select apc_rl && source install/setup.bash
    ros2 launch apc_rl apc_pointmaze.launch.py goal:=top_left namespace:=/robot1

`apc run` takes the ROS arguments launch_ros passes (`--ros-args -r __node:= -r __ns:=
--params-file FILE -p ...`): the node's name and namespace, and every config value as a parameter
under its dotted key (`apc.eta`, `node.watchdog_timeout_ms`); `params` passes more. The bridge
needs the apc_bridge package in the Python that ROS uses (`pip install -e bridge`).

`ros2 launch` is not run on the development machine: PyPI has rclpy but not launch /
launch_ros. tests/launch.rs evaluates this file with stand-ins of the launch classes and runs
its two processes with the command lines launch_ros would build; `apc launch
launch/demo_pointmaze.yaml` starts the same two processes without ROS.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, ExecuteProcess, RegisterEventHandler, Shutdown
from launch.event_handlers import OnProcessExit
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    share = get_package_share_directory("apc_rl")
    goal = LaunchConfiguration("goal")
    namespace = LaunchConfiguration("namespace")
    config = LaunchConfiguration("config")
    bridge = ExecuteProcess(
        cmd=["python3", "-m", "apc_bridge", "--transport", "rclpy", "sim", "--task", "pointmaze",
             "--goal", goal, "--lockstep", "--namespace", namespace],
        output="screen",
    )
    node = Node(
        package="apc_rl",
        executable="apc",
        name="apc",
        namespace=namespace,
        arguments=["run", "--config", config, "--checkpoint-dir", "runs/ros2"],
        # the node's watchdog and arbitrator temperature as ROS parameters (config keys)
        parameters=[{"node.watchdog_timeout_ms": 100, "apc.eta": 1.0}],
        output="screen",
    )
    return LaunchDescription([
        DeclareLaunchArgument("goal", default_value="top_left"),
        DeclareLaunchArgument("namespace", default_value=""),
        DeclareLaunchArgument(
            "config", default_value=os.path.join(share, "config", "pointmaze.yaml")),
        bridge,
        node,
        # When either process ends, stop the other.
        RegisterEventHandler(OnProcessExit(target_action=bridge, on_exit=[Shutdown()])),
        RegisterEventHandler(OnProcessExit(target_action=node, on_exit=[Shutdown()])),
    ])

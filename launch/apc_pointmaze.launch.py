"""ROS 2 launch file (Jazzy): the PointMaze bridge (rclpy transport) and the apc node.

    ros2 launch launch/apc_pointmaze.launch.py goal:=top_left

Needs ROS 2 Jazzy sourced, the bridge installed in the Python that ROS uses
(`pip install -e bridge`), and `cargo build --bin apc`. Not run on the development machine,
which has no ROS 2 install; `apc launch launch/demo_pointmaze.yaml` does the same without ROS.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, ExecuteProcess, RegisterEventHandler, Shutdown
from launch.event_handlers import OnProcessExit
from launch.substitutions import LaunchConfiguration


def generate_launch_description():
    goal = LaunchConfiguration("goal")
    config = LaunchConfiguration("config")
    bridge = ExecuteProcess(
        cmd=["python3", "-m", "apc_bridge", "--transport", "rclpy", "sim", "--task", "pointmaze",
             "--goal", goal, "--lockstep"],
        output="screen",
    )
    node = ExecuteProcess(
        cmd=["target/debug/apc", "run", "--config", config, "--checkpoint-dir", "runs/ros2"],
        output="screen",
    )
    return LaunchDescription([
        DeclareLaunchArgument("goal", default_value="top_left"),
        DeclareLaunchArgument("config", default_value="config/pointmaze.yaml"),
        bridge,
        node,
        # When either process ends, stop the other.
        RegisterEventHandler(OnProcessExit(target_action=bridge, on_exit=[Shutdown()])),
        RegisterEventHandler(OnProcessExit(target_action=node, on_exit=[Shutdown()])),
    ])

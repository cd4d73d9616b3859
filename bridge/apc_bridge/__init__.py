"""apc_bridge: gymnasium simulators (PointMaze, FrankaKitchen, CarRacing) as robots on ROS 2 topics.

- `msgs`: the ROS 2 messages as Cyclone DDS IDL mirrors with ROS 2's DDS names;
- `transport`: Cyclone DDS (no ROS install) or rclpy (ROS 2 sourced), QoS in one place;
- `envs`: each simulator as a robot: observation messages out, command messages in;
- `runner`: the lock-step protocol and the free-running loop, several namespaces at once;
- `experts` + `demo` + `bag`: scripted demonstrators recorded as rosbag2 bags.
"""

__version__ = "0.1.0"

# apc_rl configuration: a robot that is none of the three tasks, from this file and its URDF
# alone (docs/ROBOTS.md): a three-joint arm with sensor_msgs/JointState in and joint velocities
# out through ros2_control's forward_command_controller, at 50 Hz on the robot. Every key not
# given here takes its default (docs/CONFIG.md).

task:
  name: arm3
  obs_dim: 8             # 3 positions, 3 velocities, 2 target coordinates
  action_dim: 3          # one velocity per joint
  action_bound: 1.0
  max_episode_steps: 500

node:
  mode: free_running     # a real robot: act on the newest state at rate_hz
  lifecycle: true        # a managed node: configure and activate it (ros2 lifecycle set), docs/ROS.md
  rate_hz: 50.0
  watchdog_timeout_ms: 100
  features:
    kind: custom
    inputs:
      - {name: arm, topic: {name: joint_states}, type: joint_state}
      - {name: target, topic: {name: target/odom}, type: odometry}
    observation:
      - joints: {input: arm, field: position, names: urdf}
      - joints: {input: arm, field: velocity, names: urdf, normalize: {std: [1.5, 2.0, 3.0]}}
      - odometry: {input: target, fields: [pose.pose.position.x, pose.pose.position.y]}
  command:
    type: float64_multi_array   # /velocity_controller/commands of a forward_command_controller
    topic: {name: velocity_controller/commands}
    urdf: robots/arm3.urdf      # joint order and velocity limits
    scale: 1.0                  # rad/s per unit action
    limit_joints: true          # position, velocity and acceleration limits from the URDF
  acting:
    warmup: zero                # hold still until learning starts (no prior to act with)

rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    apc_rl.demonstration: '{"episodes": 100, "mean_length": 172.19, "mean_return":
      -154.20526966911032, "messages": {"/apc/step": 17319, "/cmd_vel": 17219, "/odom":
      17319}, "sim_steps_per_second": 4764.843107515532, "std_return": 21.102500079519498,
      "steps": 17219, "success_rate": 0.85, "task": "pointmaze"}'
  duration:
    nanoseconds: 173180000000
  files:
  - duration:
      nanoseconds: 173180000000
    message_count: 51857
    path: pointmaze_top_right.mcap
    starting_time:
      nanoseconds_since_epoch: 1797073644257502249
  message_count: 51857
  relative_file_paths:
  - pointmaze_top_right.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1797073644257502249
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 17319
    topic_metadata:
      name: /odom
      offered_qos_profiles: "- avoid_ros_namespace_conventions: false\n  deadline:
        {nsec: 4294967295, sec: 2147483647}\n  depth: 10\n  durability: 2\n  history:
        1\n  lifespan: {nsec: 4294967295, sec: 2147483647}\n  liveliness: 1\n  liveliness_lease_duration:
        {nsec: 4294967295, sec: 2147483647}\n  reliability: 1"
      serialization_format: cdr
      type: nav_msgs/msg/Odometry
      type_description_hash: 
        RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0
  - message_count: 17219
    topic_metadata:
      name: /cmd_vel
      offered_qos_profiles: "- avoid_ros_namespace_conventions: false\n  deadline:
        {nsec: 4294967295, sec: 2147483647}\n  depth: 10\n  durability: 2\n  history:
        1\n  lifespan: {nsec: 4294967295, sec: 2147483647}\n  liveliness: 1\n  liveliness_lease_duration:
        {nsec: 4294967295, sec: 2147483647}\n  reliability: 1"
      serialization_format: cdr
      type: geometry_msgs/msg/TwistStamped
      type_description_hash: 
        RIHS01_5f0fcd4f81d5d06ad9b4c4c63e3ea51b82d6ae4d0558f1d475229b1121db6f64
  - message_count: 17319
    topic_metadata:
      name: /apc/step
      offered_qos_profiles: "- avoid_ros_namespace_conventions: false\n  deadline:
        {nsec: 4294967295, sec: 2147483647}\n  depth: 10\n  durability: 2\n  history:
        1\n  lifespan: {nsec: 4294967295, sec: 2147483647}\n  liveliness: 1\n  liveliness_lease_duration:
        {nsec: 4294967295, sec: 2147483647}\n  reliability: 1"
      serialization_format: cdr
      type: apc_rl/msg/StepFeedback
      type_description_hash: 
        RIHS01_21888c90f503c97b617d073bfeffb8100f7eb17e4613c11201b3527eeaf7b082
  version: 8

rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    apc_rl.demonstration: '{"episodes": 100, "mean_length": 172.42, "mean_return":
      -153.8974773478302, "messages": {"/apc/step": 17342, "/cmd_vel": 17242, "/odom":
      17342}, "sim_steps_per_second": 5106.170586463528, "std_return": 19.851882730926416,
      "steps": 17242, "success_rate": 0.89, "task": "pointmaze"}'
  duration:
    nanoseconds: 173410000000
  files:
  - duration:
      nanoseconds: 173410000000
    message_count: 51926
    path: pointmaze_bottom_right.mcap
    starting_time:
      nanoseconds_since_epoch: 1797073651959752634
  message_count: 51926
  relative_file_paths:
  - pointmaze_bottom_right.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1797073651959752634
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 17342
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
  - message_count: 17242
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
  - message_count: 17342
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

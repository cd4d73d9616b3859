rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    apc_rl.demonstration: '{"episodes": 100, "mean_length": 172.98, "mean_return":
      -154.21966235582562, "messages": {"/apc/step": 17398, "/cmd_vel": 17298, "/odom":
      17398}, "sim_steps_per_second": 4451.501056951383, "std_return": 19.101601101904755,
      "steps": 17298, "success_rate": 0.89, "task": "pointmaze"}'
  duration:
    nanoseconds: 173970000000
  files:
  - duration:
      nanoseconds: 173970000000
    message_count: 52094
    path: pointmaze_bottom_left.mcap
    starting_time:
      nanoseconds_since_epoch: 1797073647989778970
  message_count: 52094
  relative_file_paths:
  - pointmaze_bottom_left.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1797073647989778970
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 17398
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
  - message_count: 17298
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
  - message_count: 17398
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

rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    apc_rl.demonstration: '{"episodes": 10, "mean_length": 1000.0, "mean_return":
      252.97805642633665, "messages": {"/apc/step": 10010, "/cmd_vel": 10000, "/odom":
      10010, "/track": 1}, "sim_steps_per_second": 2975.831752958017, "std_return":
      2.8730882100036665, "steps": 10000, "success_rate": 0.0, "task": "car_racing"}'
  duration:
    nanoseconds: 200180000000
  files:
  - duration:
      nanoseconds: 200180000000
    message_count: 30021
    path: car_racing.mcap
    starting_time:
      nanoseconds_since_epoch: 1797073712179794877
  message_count: 30021
  relative_file_paths:
  - car_racing.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1797073712179794877
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 10010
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
  - message_count: 1
    topic_metadata:
      name: /track
      offered_qos_profiles: "- avoid_ros_namespace_conventions: false\n  deadline:
        {nsec: 4294967295, sec: 2147483647}\n  depth: 1\n  durability: 1\n  history:
        1\n  lifespan: {nsec: 4294967295, sec: 2147483647}\n  liveliness: 1\n  liveliness_lease_duration:
        {nsec: 4294967295, sec: 2147483647}\n  reliability: 1"
      serialization_format: cdr
      type: nav_msgs/msg/Path
      type_description_hash: 
        RIHS01_1957a5bb3cee5da65c4e52e52b65a93df227efce4c20f8458b36e73066ca334b
  - message_count: 10000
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
  - message_count: 10010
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

rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    apc_rl.demonstration: '{"episodes": 100, "mean_length": 76.19, "mean_return":
      60.42247098592191, "messages": {"/apc/step": 7719, "/joint_command": 7619, "/joint_states":
      7719, "/kettle/odom": 7719, "/object_states": 7719}, "sim_steps_per_second":
      388.57482790122964, "std_return": 0.7184468566642038, "steps": 7619, "success_rate":
      1.0, "task": "franka_kitchen"}'
  duration:
    nanoseconds: 617440000000
  files:
  - duration:
      nanoseconds: 617440000000
    message_count: 38495
    path: franka_kitchen_slide_cabinet.mcap
    starting_time:
      nanoseconds_since_epoch: 1797073655747261921
  message_count: 38495
  relative_file_paths:
  - franka_kitchen_slide_cabinet.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1797073655747261921
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 7719
    topic_metadata:
      name: /joint_states
      offered_qos_profiles: "- avoid_ros_namespace_conventions: false\n  deadline:
        {nsec: 4294967295, sec: 2147483647}\n  depth: 10\n  durability: 2\n  history:
        1\n  lifespan: {nsec: 4294967295, sec: 2147483647}\n  liveliness: 1\n  liveliness_lease_duration:
        {nsec: 4294967295, sec: 2147483647}\n  reliability: 1"
      serialization_format: cdr
      type: sensor_msgs/msg/JointState
      type_description_hash: 
        RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
  - message_count: 7719
    topic_metadata:
      name: /object_states
      offered_qos_profiles: "- avoid_ros_namespace_conventions: false\n  deadline:
        {nsec: 4294967295, sec: 2147483647}\n  depth: 10\n  durability: 2\n  history:
        1\n  lifespan: {nsec: 4294967295, sec: 2147483647}\n  liveliness: 1\n  liveliness_lease_duration:
        {nsec: 4294967295, sec: 2147483647}\n  reliability: 1"
      serialization_format: cdr
      type: sensor_msgs/msg/JointState
      type_description_hash: 
        RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
  - message_count: 7719
    topic_metadata:
      name: /kettle/odom
      offered_qos_profiles: "- avoid_ros_namespace_conventions: false\n  deadline:
        {nsec: 4294967295, sec: 2147483647}\n  depth: 10\n  durability: 2\n  history:
        1\n  lifespan: {nsec: 4294967295, sec: 2147483647}\n  liveliness: 1\n  liveliness_lease_duration:
        {nsec: 4294967295, sec: 2147483647}\n  reliability: 1"
      serialization_format: cdr
      type: nav_msgs/msg/Odometry
      type_description_hash: 
        RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0
  - message_count: 7619
    topic_metadata:
      name: /joint_command
      offered_qos_profiles: "- avoid_ros_namespace_conventions: false\n  deadline:
        {nsec: 4294967295, sec: 2147483647}\n  depth: 10\n  durability: 2\n  history:
        1\n  lifespan: {nsec: 4294967295, sec: 2147483647}\n  liveliness: 1\n  liveliness_lease_duration:
        {nsec: 4294967295, sec: 2147483647}\n  reliability: 1"
      serialization_format: cdr
      type: sensor_msgs/msg/JointState
      type_description_hash: 
        RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
  - message_count: 7719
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

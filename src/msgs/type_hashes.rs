//! The type hashes (REP 2016's `RIHS01_...`) of the messages apc_rl exchanges, as ROS 2 Jazzy's
//! rosidl computes them, and the USER_DATA an endpoint announces them with
//! (`typehash=RIHS01_...;`, as Jazzy's rmw writes it), so that ROS 2 tools (`ros2 topic info
//! -v`, rclpy's `get_publishers_info_by_topic`) see the node's endpoints with the hash of their
//! type instead of `INVALID`.
//!
//! Written out rather than computed: a hash is a SHA-256 over the type's full description
//! (every field's ROS type, bounds and nested types), which the serde mirrors do not carry
//! (`u8` is `byte`, `char` or `uint8`), and rosidl writes it into each package's
//! `share/<pkg>/msg/<Type>.json`. tests/rclpy.rs holds this table to those files (the venv's,
//! apc_rl's own messages built by `make ros`) and to what rclpy reads from the node.

/// `pkg/msg/Type` and its hash, for every mirror in [`super`], and the two ros2-client
/// publishes itself (`/rosout`, `/parameter_events`).
pub const TYPE_HASHES: &[(&str, &str)] = &[
    (
        "rcl_interfaces/msg/Log",
        "RIHS01_e28ce254ca8abc06abf92773b74602cdbf116ed34fbaf294fb9f81da9f318eac",
    ),
    (
        "rcl_interfaces/msg/ParameterEvent",
        "RIHS01_043e627780fcad87a22d225bc2a037361dba713fca6a6b9f4b869a5aa0393204",
    ),
    (
        "builtin_interfaces/msg/Time",
        "RIHS01_b106235e25a4c5ed35098aa0a61a3ee9c9b18d197f398b0e4206cea9acf9c197",
    ),
    (
        "std_msgs/msg/Header",
        "RIHS01_f49fb3ae2cf070f793645ff749683ac6b06203e41c891e17701b1cb597ce6a01",
    ),
    (
        "std_msgs/msg/Bool",
        "RIHS01_feb91e995ff9ebd09c0cb3d2aed18b11077585839fb5db80193b62d74528f6c9",
    ),
    (
        "rosgraph_msgs/msg/Clock",
        "RIHS01_692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564",
    ),
    (
        "diagnostic_msgs/msg/KeyValue",
        "RIHS01_d68081eaa540288c5440753baecef0c4e16e81a5f78ad68902ded5100413bb42",
    ),
    (
        "diagnostic_msgs/msg/DiagnosticStatus",
        "RIHS01_b0e3e692ea2d54a8af2f4ef1930e81556a2db55216b771f8a7d2724ed47bf0e4",
    ),
    (
        "diagnostic_msgs/msg/DiagnosticArray",
        "RIHS01_5a8a36efb05fb25070fa0fb3810290c0e6cd4862b54a8fb975a1ee8dc55a333e",
    ),
    (
        "std_msgs/msg/MultiArrayDimension",
        "RIHS01_5e773a60a4c7fc8a54985f307c7837aa2994252a126c301957a24e31282c9cbe",
    ),
    (
        "std_msgs/msg/MultiArrayLayout",
        "RIHS01_4c66e6f78e740ac103a94cf63259f968e48c617e7699e829b63c21a5cb50dac6",
    ),
    (
        "std_msgs/msg/UInt8MultiArray",
        "RIHS01_5687e861b8d307a5e48b7515467ae7a5fc2daf805bd0ce6d8e9e604bade9f385",
    ),
    (
        "std_msgs/msg/Float64MultiArray",
        "RIHS01_1025ddc6b9552d191f89ef1a8d2f60f3d373e28b283d8891ddcc974e8c55397f",
    ),
    (
        "geometry_msgs/msg/Point",
        "RIHS01_6963084842a9b04494d6b2941d11444708d892da2f4b09843b9c43f42a7f6881",
    ),
    (
        "geometry_msgs/msg/Vector3",
        "RIHS01_cc12fe83e4c02719f1ce8070bfd14aecd40f75a96696a67a2a1f37f7dbb0765d",
    ),
    (
        "geometry_msgs/msg/Quaternion",
        "RIHS01_8a765f66778c8ff7c8ab94afcc590a2ed5325a1d9a076ffff38fbce36f458684",
    ),
    (
        "geometry_msgs/msg/Pose",
        "RIHS01_d501954e9476cea2996984e812054b68026ae0bfae789d9a10b23daf35cc90fa",
    ),
    (
        "geometry_msgs/msg/Twist",
        "RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a",
    ),
    (
        "geometry_msgs/msg/TwistStamped",
        "RIHS01_5f0fcd4f81d5d06ad9b4c4c63e3ea51b82d6ae4d0558f1d475229b1121db6f64",
    ),
    (
        "geometry_msgs/msg/PoseStamped",
        "RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8",
    ),
    (
        "geometry_msgs/msg/PoseWithCovariance",
        "RIHS01_9a7c0fd234b7f45c6098745ecccd773ca1085670e64107135397aee31c02e1bb",
    ),
    (
        "geometry_msgs/msg/TwistWithCovariance",
        "RIHS01_49f574f033f095d8b6cd1beaca5ca7925e296e84af1716d16c89d38b059c8c18",
    ),
    (
        "sensor_msgs/msg/JointState",
        "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e",
    ),
    (
        "nav_msgs/msg/Odometry",
        "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0",
    ),
    (
        "nav_msgs/msg/Path",
        "RIHS01_1957a5bb3cee5da65c4e52e52b65a93df227efce4c20f8458b36e73066ca334b",
    ),
    (
        "apc_rl/msg/StepFeedback",
        "RIHS01_21888c90f503c97b617d073bfeffb8100f7eb17e4613c11201b3527eeaf7b082",
    ),
    (
        "apc_rl/msg/ActorSelection",
        "RIHS01_455713494f7c5defdf5ac8ae639d55a39f6e8e3bb250685d848cc3d1914af9d4",
    ),
    (
        "apc_rl/msg/TrainingStatus",
        "RIHS01_b78350593ac479c4fc866e26d8fcf4d669f9328b1857d0804ea1b236c1a840f3",
    ),
    (
        "apc_rl/msg/Transition",
        "RIHS01_1653a2388565038ffe3bdc98a306598eab4deb7b2963e88219e3dc4139fa6867",
    ),
    (
        "apc_rl/msg/PolicySnapshot",
        "RIHS01_088a5e1b454f08f8fa718709a92d42d67e932db05f26f7bebf72990e1886874a",
    ),
    (
        "apc_rl/msg/LearnerStatus",
        "RIHS01_ed740d3f4c7bae3163da4bf94b880c88a7035f453969fb4427761c49de59e683",
    ),
    (
        "lifecycle_msgs/msg/State",
        "RIHS01_dd2d02b82f3ebc858e53c431b1e6e91f3ffc71436fc81d0715214ac6ee2107a0",
    ),
    (
        "lifecycle_msgs/msg/Transition",
        "RIHS01_c65d7b31ea134cba4f54fc867b817979be799f7452035cd35fac9b7421fb3424",
    ),
    (
        "lifecycle_msgs/msg/TransitionDescription",
        "RIHS01_c5f1cd4bb1ad2ba0e3329d4ac7015c52a674a72c1faf7974c37a33f4f6048b28",
    ),
    (
        "lifecycle_msgs/msg/TransitionEvent",
        "RIHS01_d5f8873a2f0146498f812d7885c7327ce27e463d36811d8792f35ee38c0d6c38",
    ),
];

/// The hash of `ros_type` (`pkg/msg/Type`), if apc_rl knows it.
pub fn type_hash(ros_type: &str) -> Option<&'static str> {
    TYPE_HASHES
        .iter()
        .find(|(t, _)| *t == ros_type)
        .map(|(_, h)| *h)
}

/// `pkg/msg/Type` as a DDS type name (`pkg::msg::dds_::Type_`, rosidl's).
pub fn dds_type_name(ros_type: &str) -> String {
    match ros_type.split_once("/msg/") {
        Some((pkg, name)) => format!("{pkg}::msg::dds_::{name}_"),
        None => ros_type.to_string(),
    }
}

/// The USER_DATA of an endpoint of `ros_type`: `typehash=<hash>;`, empty for a type without one.
pub fn user_data(ros_type: &str) -> Vec<u8> {
    type_hash(ros_type)
        .map(|h| format!("typehash={h};").into_bytes())
        .unwrap_or_default()
}

#[cfg(test)]
mod tests {
    #[test]
    fn every_mirror_has_a_hash_and_the_user_data_names_it() {
        let hashed = |t: &str| super::type_hash(t).is_some();
        assert!(hashed(
            &<super::super::TwistStamped as super::super::RosMessage>::ros_type()
        ));
        assert!(hashed(
            &<super::super::TrainingStatus as super::super::RosMessage>::ros_type()
        ));
        assert!(hashed(
            &<super::super::lifecycle::TransitionEvent as super::super::RosMessage>::ros_type()
        ));
        for (t, h) in super::TYPE_HASHES {
            assert!(h.starts_with("RIHS01_") && h.len() == 7 + 64, "{t}: {h}");
        }
        assert_eq!(
            super::user_data("std_msgs/msg/Bool"),
            b"typehash=RIHS01_feb91e995ff9ebd09c0cb3d2aed18b11077585839fb5db80193b62d74528f6c9;"
        );
        assert!(super::user_data("no_msgs/msg/None").is_empty());
        assert_eq!(
            super::dds_type_name("geometry_msgs/msg/TwistStamped"),
            <super::super::TwistStamped as super::super::RosMessage>::dds_type()
        );
    }
}

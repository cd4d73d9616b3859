use super::*;
use byteorder::LittleEndian;

/// `msg/<name>.msg` as (name, type) pairs, comments and blank lines skipped.
fn parse_msg_file(name: &str) -> Vec<(String, String)> {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("msg")
        .join(format!("{name}.msg"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.lines()
        .map(|line| line.split('#').next().unwrap_or("").trim())
        .filter(|line| !line.is_empty())
        .map(|line| {
            let mut parts = line.split_whitespace();
            let ty = parts.next().expect("a type").to_string();
            let field = parts
                .next()
                .unwrap_or_else(|| panic!("{name}.msg: no field name in {line:?}"));
            assert!(
                parts.next().is_none(),
                "{name}.msg: constants and defaults are not used: {line:?}"
            );
            (field.to_string(), ty)
        })
        .collect()
}

fn rosidl_type(rust: &str) -> String {
    super::schema::rosidl_type(rust)
        .unwrap_or_else(|| panic!("no rosidl type for Rust type {rust}"))
}

fn assert_matches_msg_file<M: RosMessage>() {
    let declared = parse_msg_file(M::NAME);
    let mirrored: Vec<(String, String)> = M::FIELDS
        .iter()
        .map(|(name, ty)| (name.to_string(), rosidl_type(ty)))
        .collect();
    assert_eq!(
        mirrored,
        declared,
        "{} differs from msg/{}.msg",
        M::NAME,
        M::NAME
    );
}

#[test]
fn own_messages_match_their_msg_files_field_by_field() {
    assert_matches_msg_file::<StepFeedback>();
    assert_matches_msg_file::<ActorSelection>();
    assert_matches_msg_file::<TrainingStatus>();
    assert_matches_msg_file::<Transition>();
    assert_matches_msg_file::<PolicySnapshot>();
    assert_matches_msg_file::<LearnerStatus>();
}

#[test]
fn every_msg_file_has_a_mirror() {
    let mut files: Vec<String> = std::fs::read_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/msg"))
        .expect("msg/")
        .filter_map(|e| e.ok()?.file_name().into_string().ok())
        .filter_map(|n| n.strip_suffix(".msg").map(str::to_string))
        .collect();
    files.sort();
    assert_eq!(
        files,
        [
            "ActorSelection",
            "LearnerStatus",
            "PolicySnapshot",
            "StepFeedback",
            "TrainingStatus",
            "Transition"
        ]
    );
}

#[test]
fn type_names_follow_rosidl() {
    assert_eq!(JointState::ros_type(), "sensor_msgs/msg/JointState");
    assert_eq!(Odometry::dds_type(), "nav_msgs::msg::dds_::Odometry_");
    assert_eq!(StepFeedback::dds_type(), "apc_rl::msg::dds_::StepFeedback_");
}

fn cdr<T: Serialize>(value: &T) -> String {
    let bytes = cdr_encoding::to_vec::<T, LittleEndian>(value).expect("serialise");
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn decode<T: for<'de> Deserialize<'de>>(hex: &str) -> T {
    let bytes: Vec<u8> = (0..hex.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&hex[i..i + 2], 16).unwrap())
        .collect();
    cdr_encoding::from_bytes::<T, LittleEndian>(&bytes)
        .expect("deserialise")
        .0
}

// The CDR payloads below (after the 4-byte encapsulation header) are what Cyclone DDS from
// PyPI put on the wire for the same messages, built with the bridge's IDL mirrors
// (bridge/apc_bridge/msgs.py), which are checked against ROS 2 Jazzy's definitions there.
const JOINT_STATE_FROM_CYCLONE: &str = "050000000700000005000000626173650000000002000000030000006a310000080000006a6f696e745f320002000000000000000000f83f00000000000000c00100000000000000000000000000d03f00000000";
const STEP_FEEDBACK_FROM_CYCLONE: &str =
    "03000000040000000100000000000000000000000000e8bf010001000200000009000000";

#[test]
fn joint_state_encodes_to_the_bytes_cyclone_dds_sends() {
    let msg = JointState {
        header: Header {
            stamp: Time { sec: 5, nanosec: 7 },
            frame_id: "base".into(),
        },
        name: vec!["j1".into(), "joint_2".into()],
        position: vec![1.5, -2.0],
        velocity: vec![0.25],
        effort: vec![],
    };
    assert_eq!(cdr(&msg), JOINT_STATE_FROM_CYCLONE);
    assert_eq!(decode::<JointState>(JOINT_STATE_FROM_CYCLONE), msg);
}

#[test]
fn step_feedback_encodes_to_the_bytes_cyclone_dds_sends() {
    let msg = StepFeedback {
        header: Header {
            stamp: Time { sec: 3, nanosec: 4 },
            frame_id: String::new(),
        },
        reward: -0.75,
        terminated: true,
        truncated: false,
        success: true,
        episode: 2,
        step: 9,
    };
    assert_eq!(cdr(&msg), STEP_FEEDBACK_FROM_CYCLONE);
    assert_eq!(decode::<StepFeedback>(STEP_FEEDBACK_FROM_CYCLONE), msg);
}

#[test]
fn odometry_round_trips_with_its_36_element_covariances() {
    let mut msg = Odometry {
        child_frame_id: "base_link".into(),
        ..Default::default()
    };
    msg.header.frame_id = "odom".into();
    msg.pose.pose.position.x = 1.25;
    msg.pose.covariance = Covariance(std::array::from_fn(|i| i as f64));
    msg.twist.twist.angular.z = -0.5;
    let bytes = cdr_encoding::to_vec::<Odometry, LittleEndian>(&msg).unwrap();
    // header (8 + 4 + 5, padded) + child frame (4 + 10) + pose 7 doubles + 36 + twist 6 + 36
    assert_eq!(bytes.len(), 720);
    let (back, used) = cdr_encoding::from_bytes::<Odometry, LittleEndian>(&bytes).unwrap();
    assert_eq!(back, msg);
    assert_eq!(used, bytes.len());
    assert_eq!(
        Quaternion::default().w,
        1.0,
        "an unset orientation is the identity, as upstream"
    );
}

#[test]
fn time_converts_to_and_from_nanoseconds() {
    let t = Time::from_nanos(1_797_073_304_370_974_029);
    assert_eq!((t.sec, t.nanosec), (1_797_073_304, 370_974_029));
    assert_eq!(t.as_nanos(), 1_797_073_304_370_974_029);
    assert_eq!(
        Time::from_nanos(-1),
        Time {
            sec: -1,
            nanosec: 999_999_999
        }
    );
}

#[test]
fn the_package_is_ament_cmake_and_generates_every_msg_file() {
    let root = env!("CARGO_MANIFEST_DIR");
    let xml = std::fs::read_to_string(format!("{root}/package.xml")).unwrap();
    assert!(xml.contains(r#"<package format="3">"#));
    assert!(xml.contains("<build_type>ament_cmake</build_type>"));
    assert!(xml.contains("<member_of_group>rosidl_interface_packages</member_of_group>"));
    let cmake = std::fs::read_to_string(format!("{root}/CMakeLists.txt")).unwrap();
    assert!(cmake.contains("project(apc_rl)"));
    let generate = &cmake[cmake.find("rosidl_generate_interfaces(").unwrap()..];
    let generate = &generate[..generate.find(')').unwrap()];
    for entry in std::fs::read_dir(format!("{root}/msg")).unwrap() {
        let name = entry.unwrap().file_name().into_string().unwrap();
        if name.ends_with(".msg") {
            assert!(
                generate.contains(&format!("msg/{name}")),
                "{name} not generated"
            );
        }
    }
}

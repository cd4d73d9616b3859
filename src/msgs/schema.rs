//! Message definitions in rosbag2's `ros2msg` schema form (the .msg text of a type followed by
//! each nested type's, separated by a line of 80 `=` and `MSG: pkg/Type`), generated from the
//! mirrors' field lists so a bag written by `apc record` describes exactly what it holds.

use super::*;

/// `(field name, Rust type)` pairs, as [`RosMessage::FIELDS`] lists them.
type Fields = &'static [(&'static str, &'static str)];

/// `(Rust name, package, fields)` of every mirror.
const REGISTRY: &[(&str, &str, Fields)] = &[
    ("Time", Time::PACKAGE, Time::FIELDS),
    ("Header", Header::PACKAGE, Header::FIELDS),
    (
        "MultiArrayDimension",
        MultiArrayDimension::PACKAGE,
        MultiArrayDimension::FIELDS,
    ),
    (
        "MultiArrayLayout",
        MultiArrayLayout::PACKAGE,
        MultiArrayLayout::FIELDS,
    ),
    (
        "Float64MultiArray",
        Float64MultiArray::PACKAGE,
        Float64MultiArray::FIELDS,
    ),
    (
        "UInt8MultiArray",
        UInt8MultiArray::PACKAGE,
        UInt8MultiArray::FIELDS,
    ),
    ("Point", Point::PACKAGE, Point::FIELDS),
    ("Vector3", Vector3::PACKAGE, Vector3::FIELDS),
    ("Quaternion", Quaternion::PACKAGE, Quaternion::FIELDS),
    ("Pose", Pose::PACKAGE, Pose::FIELDS),
    ("Twist", Twist::PACKAGE, Twist::FIELDS),
    ("TwistStamped", TwistStamped::PACKAGE, TwistStamped::FIELDS),
    ("PoseStamped", PoseStamped::PACKAGE, PoseStamped::FIELDS),
    (
        "PoseWithCovariance",
        PoseWithCovariance::PACKAGE,
        PoseWithCovariance::FIELDS,
    ),
    (
        "TwistWithCovariance",
        TwistWithCovariance::PACKAGE,
        TwistWithCovariance::FIELDS,
    ),
    ("JointState", JointState::PACKAGE, JointState::FIELDS),
    ("Odometry", Odometry::PACKAGE, Odometry::FIELDS),
    ("Path", Path::PACKAGE, Path::FIELDS),
    ("StepFeedback", StepFeedback::PACKAGE, StepFeedback::FIELDS),
    (
        "ActorSelection",
        ActorSelection::PACKAGE,
        ActorSelection::FIELDS,
    ),
    (
        "TrainingStatus",
        TrainingStatus::PACKAGE,
        TrainingStatus::FIELDS,
    ),
    ("Transition", Transition::PACKAGE, Transition::FIELDS),
    (
        "PolicySnapshot",
        PolicySnapshot::PACKAGE,
        PolicySnapshot::FIELDS,
    ),
    (
        "LearnerStatus",
        LearnerStatus::PACKAGE,
        LearnerStatus::FIELDS,
    ),
];

fn lookup(rust: &str) -> Option<(&'static str, Fields)> {
    REGISTRY
        .iter()
        .find(|(n, _, _)| *n == rust)
        .map(|(_, p, f)| (*p, *f))
}

/// The rosidl type a mirror's Rust field type stands for (`Vec<f64>` is `float64[]`, `Header`
/// is `std_msgs/Header`, `Covariance` is `float64[36]`); `None` for a type with no mirror.
pub fn rosidl_type(rust: &str) -> Option<String> {
    let rust: String = rust.split_whitespace().collect();
    if let Some(inner) = rust.strip_prefix("Vec<").and_then(|r| r.strip_suffix('>')) {
        return rosidl_type(inner).map(|t| format!("{t}[]"));
    }
    let builtin = match rust.as_str() {
        "f64" => "float64",
        "f32" => "float32",
        "u8" => "uint8",
        "u32" => "uint32",
        "u64" => "uint64",
        "i32" => "int32",
        "bool" => "bool",
        "String" => "string",
        "Covariance" => "float64[36]",
        other => {
            let (package, _) = lookup(other)?;
            return Some(format!("{package}/{other}"));
        }
    };
    Some(builtin.to_string())
}

fn nested(rust: &str) -> Option<&str> {
    let rust = rust.trim();
    let inner = rust
        .strip_prefix("Vec<")
        .and_then(|r| r.strip_suffix('>'))
        .unwrap_or(rust)
        .trim();
    lookup(inner).map(|_| inner)
}

fn body(fields: &[(&str, &str)]) -> String {
    fields
        .iter()
        .map(|(name, ty)| format!("{} {name}\n", rosidl_type(ty).unwrap_or_default()))
        .collect()
}

/// The `ros2msg` schema of `ros_type` (`pkg/msg/Name`), or `None` for a type with no mirror.
pub fn definition(ros_type: &str) -> Option<String> {
    let mut parts = ros_type.split('/');
    let (package, _, name) = (parts.next()?, parts.next()?, parts.next()?);
    let (p, fields) = lookup(name)?;
    if p != package {
        return None;
    }
    let mut text = body(fields);
    // Dependencies, depth first, each once.
    let mut seen: Vec<&str> = Vec::new();
    let mut stack: Vec<&str> = fields.iter().rev().filter_map(|(_, t)| nested(t)).collect();
    while let Some(dep) = stack.pop() {
        if seen.contains(&dep) {
            continue;
        }
        seen.push(dep);
        let (dp, dfields) = lookup(dep)?;
        text.push_str(&"=".repeat(80));
        text.push_str(&format!("\nMSG: {dp}/{dep}\n"));
        text.push_str(&body(dfields));
        stack.extend(dfields.iter().rev().filter_map(|(_, t)| nested(t)));
    }
    Some(text)
}

/// Every `pkg/msg/Name` with a mirror.
pub fn known_types() -> Vec<String> {
    REGISTRY
        .iter()
        .map(|(n, p, _)| format!("{p}/msg/{n}"))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn odometry_schema_lists_its_dependencies_once() {
        let d = definition("nav_msgs/msg/Odometry").unwrap();
        assert!(d.starts_with("std_msgs/Header header\nstring child_frame_id\n"));
        assert!(d.contains("MSG: geometry_msgs/PoseWithCovariance\ngeometry_msgs/Pose pose\nfloat64[36] covariance\n"));
        assert_eq!(d.matches("MSG: geometry_msgs/Vector3").count(), 1);
        assert_eq!(d.matches("MSG: builtin_interfaces/Time").count(), 1);
        assert!(definition("nav_msgs/msg/Nope").is_none());
        assert!(definition("std_msgs/msg/Odometry").is_none());
        assert_eq!(known_types().len(), REGISTRY.len());
    }
}

//! The robot description: joint names, order and limits from a URDF (read with urdf-rs).
//!
//! The order of the movable joints in the URDF is the order of the joint-velocity command
//! (Float64MultiArray on ros2_control's forward command controller), and every joint velocity
//! command is clamped to the joint's `<limit velocity=...>`.

use std::path::Path;

use thiserror::Error;

#[derive(Debug, Error)]
pub enum RobotError {
    #[error("{file}: cannot read the robot description: {reason}")]
    Urdf { file: String, reason: String },
    #[error("{file}: joint {joint:?} has no usable velocity limit ({velocity})")]
    NoVelocityLimit {
        file: String,
        joint: String,
        velocity: f64,
    },
    #[error("{file}: joint {joint:?} is not in the robot description (movable joints: {known:?})")]
    UnknownJoint {
        file: String,
        joint: String,
        known: Vec<String>,
    },
}

/// One movable joint.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    pub name: String,
    /// |velocity| limit: rad/s (revolute) or m/s (prismatic).
    pub velocity_limit: f64,
    pub lower: f64,
    pub upper: f64,
    /// Whether `[lower, upper]` bounds the joint (revolute and prismatic joints with a range;
    /// not continuous ones).
    pub has_position_limits: bool,
}

/// The movable joints of a robot, in the description's order.
#[derive(Debug, Clone)]
pub struct Robot {
    pub name: String,
    pub joints: Vec<Joint>,
}

impl Robot {
    pub fn from_urdf_file(path: impl AsRef<Path>) -> Result<Self, RobotError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| RobotError::Urdf {
            file: path.display().to_string(),
            reason: e.to_string(),
        })?;
        Self::from_urdf_str(&path.display().to_string(), &text)
    }

    pub fn from_urdf_str(file: &str, text: &str) -> Result<Self, RobotError> {
        let urdf = urdf_rs::read_from_string(text).map_err(|e| RobotError::Urdf {
            file: file.to_string(),
            reason: e.to_string(),
        })?;
        let mut joints = Vec::new();
        for joint in &urdf.joints {
            use urdf_rs::JointType::*;
            if !matches!(joint.joint_type, Revolute | Continuous | Prismatic) {
                continue;
            }
            let velocity = joint.limit.velocity;
            if !(velocity.is_finite() && velocity > 0.0) {
                return Err(RobotError::NoVelocityLimit {
                    file: file.to_string(),
                    joint: joint.name.clone(),
                    velocity,
                });
            }
            let (lower, upper) = (joint.limit.lower, joint.limit.upper);
            joints.push(Joint {
                name: joint.name.clone(),
                velocity_limit: velocity,
                lower,
                upper,
                has_position_limits: joint.joint_type != Continuous
                    && lower.is_finite()
                    && upper.is_finite()
                    && lower < upper,
            });
        }
        Ok(Self {
            name: urdf.name,
            joints,
        })
    }

    pub fn joint_names(&self) -> Vec<String> {
        self.joints.iter().map(|j| j.name.clone()).collect()
    }

    /// Checks that `names` are joints of this robot (e.g. a config's joint list).
    pub fn check_joints(&self, file: &str, names: &[String]) -> Result<(), RobotError> {
        for name in names {
            if !self.joints.iter().any(|j| &j.name == name) {
                return Err(RobotError::UnknownJoint {
                    file: file.to_string(),
                    joint: name.clone(),
                    known: self.joint_names(),
                });
            }
        }
        Ok(())
    }

    /// Clamps each velocity (in joint order) to its limit; returns whether any was clamped.
    pub fn clamp_velocities(&self, velocities: &mut [f64]) -> bool {
        let mut clamped = false;
        for (v, joint) in velocities.iter_mut().zip(&self.joints) {
            let limited = v.clamp(-joint.velocity_limit, joint.velocity_limit);
            clamped |= limited != *v;
            *v = limited;
        }
        clamped
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SHIPPED: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/robots/franka_kitchen.urdf");

    #[test]
    fn shipped_franka_description_has_the_simulators_nine_joints_and_limits() {
        let robot = Robot::from_urdf_file(SHIPPED).unwrap();
        let names = robot.joint_names();
        let expected: Vec<String> = (1..=7)
            .map(|i| format!("robot:panda0_joint{i}"))
            .chain([
                "robot:panda0_finger_joint1".into(),
                "robot:panda0_finger_joint2".into(),
            ])
            .collect();
        assert_eq!(names, expected);
        let limits: Vec<f64> = robot.joints.iter().map(|j| j.velocity_limit).collect();
        // Franka Emika's published limits: 2.175 rad/s (joints 1-4), 2.61 (5-7), 0.2 m/s fingers
        assert_eq!(
            limits,
            [2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61, 0.2, 0.2]
        );
    }

    #[test]
    fn velocities_are_clamped_to_each_joints_limit() {
        let robot = Robot::from_urdf_file(SHIPPED).unwrap();
        let mut v = [3.0, -3.0, 1.0, 0.0, 2.7, -2.0, 2.61, 0.5, -0.1];
        assert!(robot.clamp_velocities(&mut v));
        assert_eq!(v, [2.175, -2.175, 1.0, 0.0, 2.61, -2.0, 2.61, 0.2, -0.1]);
        let mut fine = [0.1; 9];
        assert!(!robot.clamp_velocities(&mut fine));
    }

    #[test]
    fn bad_descriptions_are_named_errors() {
        let err = Robot::from_urdf_str("x.urdf", "<robot name='r'><joint").unwrap_err();
        assert!(err.to_string().starts_with("x.urdf: cannot read"), "{err}");
        let no_limit = r#"<robot name="r"><link name="a"/><link name="b"/>
            <joint name="j" type="revolute"><parent link="a"/><child link="b"/>
            <limit lower="-1" upper="1" effort="1" velocity="0"/></joint></robot>"#;
        let err = Robot::from_urdf_str("r.urdf", no_limit).unwrap_err();
        assert!(
            matches!(err, RobotError::NoVelocityLimit { ref joint, .. } if joint == "j"),
            "{err}"
        );
        let robot = Robot::from_urdf_file(SHIPPED).unwrap();
        let err = robot
            .check_joints("cfg.yaml", &["elbow".to_string()])
            .unwrap_err();
        assert!(
            err.to_string()
                .contains("\"elbow\" is not in the robot description"),
            "{err}"
        );
    }
}

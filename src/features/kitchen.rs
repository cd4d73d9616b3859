//! FrankaKitchen: the simulator's 59-D observation from three topics.
//!
//! Order (the simulator's own, which the bridge's tests check against MuJoCo):
//! robot joint positions (9, in the robot description's joint order), robot joint velocities
//! (9), object joint positions (14, configured order), kettle position (3), kettle orientation
//! as (w, x, y, z) (MuJoCo's order; the message carries x, y, z, w), object joint velocities
//! (14), kettle linear velocity (3), kettle angular velocity (3).

use std::collections::HashMap;

use super::{FeatureError, check_finite};
use crate::msgs::{JointState, Odometry};

pub const OBS_DIM: usize = 59;

/// The 14 hinge and slide joints of the kitchen's objects, in the simulator's order.
pub const OBJECT_JOINTS: [&str; 14] = [
    "knob_Joint_1",
    "bottom_right_burner",
    "knob_Joint_2",
    "bottom_left_burner",
    "knob_Joint_3",
    "top_right_burner",
    "knob_Joint_4",
    "top_left_burner",
    "light_switch",
    "light_joint",
    "slide_cabinet",
    "left_hinge_cabinet",
    "right_hinge_cabinet",
    "microwave",
];

/// Positions and velocities of `joints`, in that order, from a JointState matched by name.
///
/// Every configured joint must be there, and no other: a joint the robot reports that the
/// configuration does not know means the two disagree about the robot, which is an error.
pub fn joints_by_name(
    topic: &str,
    msg: &JointState,
    joints: &[String],
) -> Result<(Vec<f64>, Vec<f64>), FeatureError> {
    let n = msg.name.len();
    for (field, len) in [
        ("position", msg.position.len()),
        ("velocity", msg.velocity.len()),
    ] {
        if len != n {
            return Err(FeatureError::WrongLength {
                topic: topic.to_string(),
                field: field.to_string(),
                got: len,
                expected: n,
            });
        }
    }
    let mut index: HashMap<&str, usize> = HashMap::with_capacity(n);
    for (i, name) in msg.name.iter().enumerate() {
        if index.insert(name.as_str(), i).is_some() {
            return Err(FeatureError::Invalid {
                topic: topic.to_string(),
                reason: format!("joint {name:?} appears twice"),
            });
        }
        if !joints.iter().any(|j| j == name) {
            return Err(FeatureError::UnknownJoint {
                topic: topic.to_string(),
                joint: name.clone(),
            });
        }
    }
    let mut position = Vec::with_capacity(joints.len());
    let mut velocity = Vec::with_capacity(joints.len());
    for joint in joints {
        let &i = index
            .get(joint.as_str())
            .ok_or_else(|| FeatureError::MissingJoint {
                topic: topic.to_string(),
                joint: joint.clone(),
            })?;
        for (field, value) in [("position", msg.position[i]), ("velocity", msg.velocity[i])] {
            if !value.is_finite() {
                return Err(FeatureError::NonFinite {
                    topic: topic.to_string(),
                    field: format!("{field} of {joint}"),
                    value,
                });
            }
        }
        position.push(msg.position[i]);
        velocity.push(msg.velocity[i]);
    }
    Ok((position, velocity))
}

/// The topics and joint lists of one kitchen observation.
#[derive(Debug, Clone)]
pub struct KitchenFeatures {
    pub robot_joints: Vec<String>,
    pub object_joints: Vec<String>,
}

impl KitchenFeatures {
    /// # Shapes
    /// returns `[9 + 9 + 14 + 7 + 14 + 6]` = `[59]` with the default joint lists
    pub fn observation(
        &self,
        joint_states: (&str, &JointState),
        object_states: (&str, &JointState),
        kettle: (&str, &Odometry),
    ) -> Result<Vec<f64>, FeatureError> {
        let (q, qd) = joints_by_name(joint_states.0, joint_states.1, &self.robot_joints)?;
        let (oq, oqd) = joints_by_name(object_states.0, object_states.1, &self.object_joints)?;
        let pose = &kettle.1.pose.pose;
        let twist = &kettle.1.twist.twist;
        let kettle_pose = [
            pose.position.x,
            pose.position.y,
            pose.position.z,
            pose.orientation.w,
            pose.orientation.x,
            pose.orientation.y,
            pose.orientation.z,
        ];
        let kettle_twist = [
            twist.linear.x,
            twist.linear.y,
            twist.linear.z,
            twist.angular.x,
            twist.angular.y,
            twist.angular.z,
        ];
        check_finite(
            kettle.0,
            &[
                "position.x",
                "position.y",
                "position.z",
                "orientation.w",
                "orientation.x",
                "orientation.y",
                "orientation.z",
            ],
            &kettle_pose,
        )?;
        check_finite(
            kettle.0,
            &[
                "linear.x",
                "linear.y",
                "linear.z",
                "angular.x",
                "angular.y",
                "angular.z",
            ],
            &kettle_twist,
        )?;
        let mut obs = Vec::with_capacity(self.dim());
        obs.extend_from_slice(&q);
        obs.extend_from_slice(&qd);
        obs.extend_from_slice(&oq);
        obs.extend_from_slice(&kettle_pose);
        obs.extend_from_slice(&oqd);
        obs.extend_from_slice(&kettle_twist);
        Ok(obs)
    }

    pub fn dim(&self) -> usize {
        2 * self.robot_joints.len() + 2 * self.object_joints.len() + 13
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn robot_joints() -> Vec<String> {
        (1..=7)
            .map(|i| format!("robot:panda0_joint{i}"))
            .chain([
                "robot:panda0_finger_joint1".into(),
                "robot:panda0_finger_joint2".into(),
            ])
            .collect()
    }

    fn features() -> KitchenFeatures {
        KitchenFeatures {
            robot_joints: robot_joints(),
            object_joints: OBJECT_JOINTS.iter().map(|s| s.to_string()).collect(),
        }
    }

    fn states(names: &[String], offset: f64) -> JointState {
        JointState {
            name: names.to_vec(),
            position: (0..names.len()).map(|i| offset + i as f64).collect(),
            velocity: (0..names.len()).map(|i| -(offset + i as f64)).collect(),
            ..Default::default()
        }
    }

    fn kettle() -> Odometry {
        let mut odom = Odometry::default();
        odom.pose.pose.position.x = 0.1;
        odom.pose.pose.orientation.w = 0.9;
        odom.pose.pose.orientation.z = 0.4;
        odom.twist.twist.angular.z = 0.7;
        odom
    }

    #[test]
    fn observation_has_the_simulators_layout() {
        let f = features();
        let obs = f
            .observation(
                ("/joint_states", &states(&f.robot_joints, 0.0)),
                ("/object_states", &states(&f.object_joints, 100.0)),
                ("/kettle/odom", &kettle()),
            )
            .unwrap();
        assert_eq!(obs.len(), OBS_DIM);
        assert_eq!(&obs[0..3], &[0.0, 1.0, 2.0]); // joint positions
        assert_eq!(obs[9], -0.0); // first joint velocity
        assert_eq!(obs[18], 100.0); // first object position
        assert_eq!(&obs[32..39], &[0.1, 0.0, 0.0, 0.9, 0.0, 0.0, 0.4]); // kettle pose, w first
        assert_eq!(obs[39], -100.0); // first object velocity
        assert_eq!(obs[58], 0.7); // kettle yaw rate last
    }

    #[test]
    fn joints_are_matched_by_name_not_position() {
        let f = features();
        let ordered = states(&f.robot_joints, 0.0);
        let mut order: Vec<usize> = (0..9).collect();
        order.reverse();
        order.swap(2, 5);
        let shuffled = JointState {
            name: order.iter().map(|&i| ordered.name[i].clone()).collect(),
            position: order.iter().map(|&i| ordered.position[i]).collect(),
            velocity: order.iter().map(|&i| ordered.velocity[i]).collect(),
            ..Default::default()
        };
        let a = joints_by_name("/joint_states", &ordered, &f.robot_joints).unwrap();
        let b = joints_by_name("/joint_states", &shuffled, &f.robot_joints).unwrap();
        assert_eq!(a, b);
    }

    #[test]
    fn bad_joint_states_are_named_errors() {
        let f = features();
        let mut missing = states(&f.robot_joints, 0.0);
        missing.name.pop();
        missing.position.pop();
        missing.velocity.pop();
        assert_eq!(
            joints_by_name("/joint_states", &missing, &f.robot_joints).unwrap_err(),
            FeatureError::MissingJoint {
                topic: "/joint_states".into(),
                joint: "robot:panda0_finger_joint2".into()
            }
        );
        let mut unknown = states(&f.robot_joints, 0.0);
        unknown.name[3] = "elbow".into();
        assert_eq!(
            joints_by_name("/joint_states", &unknown, &f.robot_joints)
                .unwrap_err()
                .kind(),
            "unknown_joint"
        );
        let mut short = states(&f.robot_joints, 0.0);
        short.velocity.truncate(8);
        assert!(matches!(
            joints_by_name("/joint_states", &short, &f.robot_joints).unwrap_err(),
            FeatureError::WrongLength {
                got: 8,
                expected: 9,
                ..
            }
        ));
        let mut nan = states(&f.robot_joints, 0.0);
        nan.position[4] = f64::NAN;
        let err = joints_by_name("/joint_states", &nan, &f.robot_joints).unwrap_err();
        assert!(
            err.to_string().contains("position of robot:panda0_joint5"),
            "{err}"
        );
    }
}

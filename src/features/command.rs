//! From an action to the command message a robot takes, and back (for demonstrations).
//!
//! Planar commands (geometry_msgs/Twist, or TwistStamped in lock-step):
//! - PointMaze: `linear.x, linear.y` = the 2-D force;
//! - CarRacing: `angular.z` = steering (positive turns left), `linear.x` = throttle, where
//!   negative values brake.
//!
//! Joint commands: joint velocities = `scale * action`, in the robot description's joint order,
//! clamped to each joint's URDF velocity limit; as std_msgs/Float64MultiArray (ros2_control's
//! forward command controller) or as sensor_msgs/JointState with names and the velocity field
//! (stamped: the convention of Isaac Sim's ROS 2 bridge, used in lock-step).

use serde::{Deserialize, Serialize};

use super::{FeatureError, check_finite};
use crate::msgs::{
    Float64MultiArray, Header, JointState, MultiArrayDimension, MultiArrayLayout, Twist,
    TwistStamped,
};
use crate::robot::Robot;

/// Which message a command goes out as (a config choice).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CommandType {
    Twist,
    TwistStamped,
    Float64MultiArray,
    JointState,
}

impl CommandType {
    pub fn is_stamped(self) -> bool {
        matches!(self, Self::TwistStamped | Self::JointState)
    }
}

/// How action components map onto a planar command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PlanarLayout {
    /// action = (linear.x, linear.y)
    Holonomic,
    /// action = (angular.z steering, linear.x throttle)
    SteerThrottle,
}

/// A command ready to publish.
#[derive(Debug, Clone, PartialEq)]
pub enum Command {
    Twist(Twist),
    TwistStamped(TwistStamped),
    Float64MultiArray(Float64MultiArray),
    JointState(JointState),
}

/// What the action-to-command mapping needs to know.
#[derive(Debug, Clone)]
pub enum CommandMapping {
    Planar {
        layout: PlanarLayout,
    },
    /// Joint velocities; `order[k]` is the robot (URDF) joint of the command's k-th entry.
    Joints {
        robot: Robot,
        scale: f64,
        order: Vec<usize>,
    },
}

/// The outcome of mapping one action.
#[derive(Debug, Clone, PartialEq)]
pub struct MappedCommand {
    pub command: Command,
    /// a joint velocity was clamped to its URDF limit
    pub clamped: bool,
}

impl CommandMapping {
    /// Joint commands for `robot` with the command's entries in the order of `joints` (a
    /// ros2_control forward_command_controller's `joints:` list), or the URDF's order when it is
    /// empty. Every URDF joint must be listed once, and nothing else.
    pub fn joints(robot: Robot, scale: f64, joints: &[String]) -> Result<Self, String> {
        let names = robot.joint_names();
        let order = if joints.is_empty() {
            (0..names.len()).collect()
        } else {
            let mut order = Vec::with_capacity(joints.len());
            for j in joints {
                let Some(i) = names.iter().position(|n| n == j) else {
                    return Err(format!(
                        "node.command.joints: `{j}` is not a joint of the robot (its joints: {})",
                        names.join(", ")
                    ));
                };
                if order.contains(&i) {
                    return Err(format!("node.command.joints: `{j}` is listed twice"));
                }
                order.push(i);
            }
            if let Some(missing) = (0..names.len()).find(|i| !order.contains(i)) {
                return Err(format!(
                    "node.command.joints: `{}` is missing (list every joint of the robot once)",
                    names[missing]
                ));
            }
            order
        };
        Ok(Self::Joints {
            robot,
            scale,
            order,
        })
    }

    pub fn action_dim(&self) -> usize {
        match self {
            Self::Planar { .. } => 2,
            Self::Joints { robot, .. } => robot.joints.len(),
        }
    }

    /// Maps an action; a non-finite or wrong-length action is an error and nothing is built.
    pub fn command(
        &self,
        kind: CommandType,
        action: &[f64],
        header: &Header,
    ) -> Result<MappedCommand, FeatureError> {
        let topic = "action";
        if action.len() != self.action_dim() {
            return Err(FeatureError::WrongLength {
                topic: topic.into(),
                field: "action".into(),
                got: action.len(),
                expected: self.action_dim(),
            });
        }
        check_finite(topic, &[], action)?;
        match self {
            Self::Planar { layout } => {
                let mut twist = Twist::default();
                match layout {
                    PlanarLayout::Holonomic => {
                        twist.linear.x = action[0];
                        twist.linear.y = action[1];
                    }
                    PlanarLayout::SteerThrottle => {
                        twist.angular.z = action[0];
                        twist.linear.x = action[1];
                    }
                }
                let command = match kind {
                    CommandType::Twist => Command::Twist(twist),
                    CommandType::TwistStamped => Command::TwistStamped(TwistStamped {
                        header: header.clone(),
                        twist,
                    }),
                    other => {
                        return Err(FeatureError::Invalid {
                            topic: topic.into(),
                            reason: format!("a planar command cannot be sent as {other:?}"),
                        });
                    }
                };
                Ok(MappedCommand {
                    command,
                    clamped: false,
                })
            }
            Self::Joints {
                robot,
                scale,
                order,
            } => {
                let mut by_joint: Vec<f64> = action.iter().map(|a| a * scale).collect();
                let clamped = robot.clamp_velocities(&mut by_joint);
                let velocity: Vec<f64> = order.iter().map(|&i| by_joint[i]).collect();
                let names = robot.joint_names();
                let command = match kind {
                    CommandType::Float64MultiArray => {
                        Command::Float64MultiArray(Float64MultiArray {
                            layout: MultiArrayLayout {
                                dim: vec![MultiArrayDimension {
                                    label: "joints".into(),
                                    size: velocity.len() as u32,
                                    stride: velocity.len() as u32,
                                }],
                                data_offset: 0,
                            },
                            data: velocity,
                        })
                    }
                    CommandType::JointState => Command::JointState(JointState {
                        header: header.clone(),
                        name: order.iter().map(|&i| names[i].clone()).collect(),
                        velocity,
                        ..Default::default()
                    }),
                    other => {
                        return Err(FeatureError::Invalid {
                            topic: topic.into(),
                            reason: format!("a joint command cannot be sent as {other:?}"),
                        });
                    }
                };
                Ok(MappedCommand { command, clamped })
            }
        }
    }

    /// The zero command: what the robot gets when anything is wrong.
    pub fn zero(&self, kind: CommandType, header: &Header) -> Result<Command, FeatureError> {
        self.command(kind, &vec![0.0; self.action_dim()], header)
            .map(|m| m.command)
    }

    /// The action a recorded command stands for (demonstrations from bags): the inverse of
    /// [`Self::command`] up to the clamping.
    pub fn action(&self, topic: &str, command: &Command) -> Result<Vec<f64>, FeatureError> {
        let action = match (self, command) {
            (
                Self::Planar { layout },
                Command::Twist(t) | Command::TwistStamped(TwistStamped { twist: t, .. }),
            ) => match layout {
                PlanarLayout::Holonomic => vec![t.linear.x, t.linear.y],
                PlanarLayout::SteerThrottle => vec![t.angular.z, t.linear.x],
            },
            (
                Self::Joints {
                    robot,
                    scale,
                    order,
                },
                Command::Float64MultiArray(m),
            ) => {
                if m.data.len() != robot.joints.len() {
                    return Err(FeatureError::WrongLength {
                        topic: topic.into(),
                        field: "data".into(),
                        got: m.data.len(),
                        expected: robot.joints.len(),
                    });
                }
                let mut action = vec![0.0; m.data.len()];
                for (k, &i) in order.iter().enumerate() {
                    action[i] = m.data[k] / scale;
                }
                action
            }
            (Self::Joints { robot, scale, .. }, Command::JointState(js)) => {
                let msg = JointState {
                    position: js.velocity.clone(),
                    ..js.clone()
                };
                let (velocity, _) =
                    super::kitchen::joints_by_name(topic, &msg, &robot.joint_names())?;
                velocity.iter().map(|v| v / scale).collect()
            }
            (_, other) => {
                return Err(FeatureError::Invalid {
                    topic: topic.into(),
                    reason: format!("{other:?} does not fit this command mapping"),
                });
            }
        };
        check_finite(topic, &[], &action)?;
        Ok(action)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msgs::Time;

    fn robot() -> Robot {
        Robot::from_urdf_file(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/robots/franka_kitchen.urdf"
        ))
        .unwrap()
    }

    fn header() -> Header {
        Header {
            stamp: Time { sec: 4, nanosec: 5 },
            frame_id: String::new(),
        }
    }

    #[test]
    fn planar_layouts_put_the_action_where_the_robot_reads_it() {
        let maze = CommandMapping::Planar {
            layout: PlanarLayout::Holonomic,
        };
        let Command::TwistStamped(t) = maze
            .command(CommandType::TwistStamped, &[0.5, -0.25], &header())
            .unwrap()
            .command
        else {
            panic!("stamped")
        };
        assert_eq!(
            (t.twist.linear.x, t.twist.linear.y, t.header.stamp),
            (0.5, -0.25, header().stamp)
        );
        let car = CommandMapping::Planar {
            layout: PlanarLayout::SteerThrottle,
        };
        let Command::Twist(t) = car
            .command(CommandType::Twist, &[0.3, -0.8], &header())
            .unwrap()
            .command
        else {
            panic!("twist")
        };
        assert_eq!((t.angular.z, t.linear.x, t.linear.y), (0.3, -0.8, 0.0));
        assert_eq!(
            car.action("/cmd_vel", &Command::Twist(t)).unwrap(),
            vec![0.3, -0.8]
        );
    }

    #[test]
    fn joint_commands_are_scaled_ordered_and_clamped_to_the_urdf() {
        let mapping = CommandMapping::joints(robot(), 2.0, &[]).unwrap();
        let action = [1.0, 0.5, -1.0, 0.0, 1.0, 0.1, -0.2, 0.3, -0.05];
        let mapped = mapping
            .command(CommandType::Float64MultiArray, &action, &header())
            .unwrap();
        let Command::Float64MultiArray(m) = &mapped.command else {
            panic!("array")
        };
        assert_eq!(m.data, vec![2.0, 1.0, -2.0, 0.0, 2.0, 0.2, -0.4, 0.2, -0.1]);
        assert!(
            mapped.clamped,
            "0.6 m/s on a finger is over its 0.2 m/s limit"
        );
        let mapped = mapping
            .command(CommandType::JointState, &[0.1; 9], &header())
            .unwrap();
        let Command::JointState(js) = &mapped.command else {
            panic!("joint state")
        };
        assert_eq!(js.name, robot().joint_names());
        assert_eq!(js.velocity.len(), 9);
        assert!(js.position.is_empty() && js.header.stamp == header().stamp && !mapped.clamped);
        let back = mapping.action("/joint_command", &mapped.command).unwrap();
        assert!(back.iter().all(|a| (a - 0.1).abs() < 1e-12));
    }

    #[test]
    fn a_joints_list_orders_the_command_as_the_controller_expects_and_maps_back() {
        let names = robot().joint_names();
        let mut listed = names.clone();
        listed.reverse();
        let mapping = CommandMapping::joints(robot(), 1.0, &listed).unwrap();
        let action: Vec<f64> = (0..9).map(|i| 0.01 * f64::from(i)).collect();
        let mapped = mapping
            .command(CommandType::Float64MultiArray, &action, &header())
            .unwrap();
        let Command::Float64MultiArray(m) = &mapped.command else {
            panic!("array")
        };
        let mut reversed = action.clone();
        reversed.reverse();
        assert_eq!(m.data, reversed, "entries in the listed order");
        let back = mapping.action("/cmd", &mapped.command).unwrap();
        assert_eq!(
            back, action,
            "a recorded command maps back to the URDF order"
        );
        let mapped = mapping
            .command(CommandType::JointState, &action, &header())
            .unwrap();
        let Command::JointState(js) = &mapped.command else {
            panic!("joint state")
        };
        assert_eq!(js.name, listed);
        assert_eq!(js.velocity, reversed);
        // a list that is not a permutation of the URDF's joints is refused by name
        let mut unknown = names.clone();
        unknown[0] = "elbow".into();
        let err = CommandMapping::joints(robot(), 1.0, &unknown).unwrap_err();
        assert!(err.contains("`elbow` is not a joint"), "{err}");
        let mut twice = names.clone();
        twice[1] = names[0].clone();
        let err = CommandMapping::joints(robot(), 1.0, &twice).unwrap_err();
        assert!(err.contains("listed twice"), "{err}");
        let err = CommandMapping::joints(robot(), 1.0, &names[..8]).unwrap_err();
        assert!(err.contains("is missing"), "{err}");
    }

    #[test]
    fn bad_actions_build_no_command() {
        let mapping = CommandMapping::Planar {
            layout: PlanarLayout::Holonomic,
        };
        assert_eq!(
            mapping
                .command(CommandType::Twist, &[f64::NAN, 0.0], &header())
                .unwrap_err()
                .kind(),
            "non_finite"
        );
        assert_eq!(
            mapping
                .command(CommandType::Twist, &[0.0], &header())
                .unwrap_err()
                .kind(),
            "wrong_length"
        );
        assert_eq!(
            mapping
                .command(CommandType::JointState, &[0.0, 0.0], &header())
                .unwrap_err()
                .kind(),
            "invalid"
        );
        let Command::Twist(zero) = mapping.zero(CommandType::Twist, &header()).unwrap() else {
            panic!()
        };
        assert_eq!(zero, Twist::default());
    }
}

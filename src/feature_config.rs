//! One task descriptor for everything that reads a robot's topics: the config's
//! `node.features` (a preset or custom inputs and terms) expanded into its inputs (topic, QoS,
//! message type, latched or not) and the resolved [`FeatureSpec`]. The node subscribes to the
//! inputs, bag alignment reads them, the recorder records them and the latency probe publishes
//! them, all from this one list.
//!
//! The three tasks are presets written as the same inputs and terms ([`expand`]), so
//! `kind: pointmaze` and its expansion written out as `kind: custom` are the same features
//! (tested in `features::spec`).

use crate::config::Config;
use crate::features::kitchen::OBJECT_JOINTS;
use crate::features::spec::{
    FeatureSpec, InputType, JointField, JointNames, OtherJoints, TermSpec,
};
use crate::node_config::{FeaturesConfig, InputConfig, TopicConfig, Topics};
use crate::robot::Robot;

/// The robot description `node.command.urdf` names.
pub fn robot_of(config: &Config) -> Result<Robot, String> {
    let path = config
        .node
        .command
        .urdf
        .as_ref()
        .ok_or("node.command.urdf: joint features and commands need the robot description")?;
    Robot::from_urdf_file(path).map_err(|e| e.to_string())
}

fn input(name: &str, topic: &TopicConfig, kind: InputType, latched: bool) -> InputConfig {
    InputConfig {
        name: name.into(),
        topic: topic.clone(),
        kind,
        latched,
    }
}

fn odometry(input: &str, fields: &[&str]) -> TermSpec {
    TermSpec::Odometry {
        input: input.into(),
        fields: fields.iter().map(|f| f.to_string()).collect(),
        normalize: None,
    }
}

fn joints(input: &str, field: JointField, names: JointNames) -> TermSpec {
    TermSpec::Joints {
        input: input.into(),
        field,
        names,
        others: OtherJoints::Error,
        normalize: None,
    }
}

/// The inputs and terms of `features` (a preset's inputs are the named `topics`).
pub fn expand(features: &FeaturesConfig, topics: &Topics) -> (Vec<InputConfig>, Vec<TermSpec>) {
    match features {
        FeaturesConfig::Pointmaze => (
            vec![input("odom", &topics.odom, InputType::Odometry, false)],
            vec![odometry(
                "odom",
                &[
                    "pose.pose.position.x",
                    "pose.pose.position.y",
                    "twist.twist.linear.x",
                    "twist.twist.linear.y",
                ],
            )],
        ),
        FeaturesConfig::FrankaKitchen { object_joints } => {
            let objects = JointNames::List(if object_joints.is_empty() {
                OBJECT_JOINTS.iter().map(|s| s.to_string()).collect()
            } else {
                object_joints.clone()
            });
            let urdf = || JointNames::Keyword("urdf".into());
            (
                vec![
                    input(
                        "joint_states",
                        &topics.joint_states,
                        InputType::JointState,
                        false,
                    ),
                    input(
                        "object_states",
                        &topics.object_states,
                        InputType::JointState,
                        false,
                    ),
                    input(
                        "kettle_odom",
                        &topics.kettle_odom,
                        InputType::Odometry,
                        false,
                    ),
                ],
                vec![
                    joints("joint_states", JointField::Position, urdf()),
                    joints("joint_states", JointField::Velocity, urdf()),
                    joints("object_states", JointField::Position, objects.clone()),
                    odometry(
                        "kettle_odom",
                        &[
                            "pose.pose.position.x",
                            "pose.pose.position.y",
                            "pose.pose.position.z",
                            "pose.pose.orientation.w",
                            "pose.pose.orientation.x",
                            "pose.pose.orientation.y",
                            "pose.pose.orientation.z",
                        ],
                    ),
                    joints("object_states", JointField::Velocity, objects),
                    odometry(
                        "kettle_odom",
                        &[
                            "twist.twist.linear.x",
                            "twist.twist.linear.y",
                            "twist.twist.linear.z",
                            "twist.twist.angular.x",
                            "twist.twist.angular.y",
                            "twist.twist.angular.z",
                        ],
                    ),
                ],
            )
        }
        FeaturesConfig::CarRacing {
            half_width,
            lookahead,
            stride,
        } => (
            vec![
                input("odom", &topics.odom, InputType::Odometry, false),
                input("track", &topics.track, InputType::Path, true),
            ],
            vec![TermSpec::TrackFrame {
                odom: "odom".into(),
                track: "track".into(),
                half_width: *half_width,
                lookahead: *lookahead,
                stride: *stride,
            }],
        ),
        FeaturesConfig::Custom {
            inputs,
            observation,
        } => (inputs.clone(), observation.clone()),
    }
}

/// A config's features, ready: the inputs (topics as configured, not yet resolved under a
/// namespace) and the spec that makes the observation from one message of each.
#[derive(Clone, Debug)]
pub struct TaskFeatures {
    pub inputs: Vec<InputConfig>,
    pub spec: FeatureSpec,
}

impl TaskFeatures {
    /// The features of `config`, resolved against its robot description when a term reads
    /// `urdf` joints, and checked against `task.obs_dim`.
    pub fn from_config(config: &Config) -> Result<Self, String> {
        let (inputs, terms) = expand(&config.node.features, &config.node.topics);
        let urdf = terms.iter().any(|t| {
            matches!(
                t,
                TermSpec::Joints {
                    names: JointNames::Keyword(_),
                    ..
                }
            )
        });
        let robot_joints = if urdf {
            Some(robot_of(config)?.joint_names())
        } else {
            None
        };
        if let Some(i) = inputs
            .iter()
            .find(|i| i.kind == InputType::Path && !i.latched)
        {
            return Err(format!(
                "node.features: input {:?} is a path: paths are latched (latched: true)",
                i.name
            ));
        }
        let infos: Vec<_> = inputs.iter().map(InputConfig::info).collect();
        let spec = FeatureSpec::resolve(&infos, &terms, robot_joints.as_deref())
            .map_err(|e| format!("node.features: {e}"))?;
        if spec.dim() != config.task.obs_dim {
            return Err(format!(
                "node.features make {} values but task.obs_dim is {}",
                spec.dim(),
                config.task.obs_dim
            ));
        }
        Ok(Self { inputs, spec })
    }

    /// The inputs every step reads (not latched), by index.
    pub fn step_inputs(&self) -> Vec<usize> {
        (0..self.inputs.len())
            .filter(|&i| !self.inputs[i].latched)
            .collect()
    }

    /// The first JointState input every step reads: where the joint limiter takes the joints'
    /// positions from.
    pub fn joint_state_input(&self) -> Option<usize> {
        (0..self.inputs.len())
            .find(|&i| !self.inputs[i].latched && self.inputs[i].kind == InputType::JointState)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The YAML block after `<!-- preset: NAME -->` in docs/ROBOTS.md.
    fn written_out(name: &str) -> FeaturesConfig {
        let doc = include_str!("../docs/ROBOTS.md");
        let marker = format!("<!-- preset: {name} -->");
        let after = &doc[doc.find(&marker).expect("the preset is written out") + marker.len()..];
        let start = after.find("```yaml\n").expect("a yaml block") + "```yaml\n".len();
        let block = &after[start..start + after[start..].find("```").expect("closed")];
        serde_yaml::from_str(block).unwrap_or_else(|e| panic!("{name}: {e}\n{block}"))
    }

    #[test]
    fn the_three_tasks_written_out_in_docs_robots_md_are_their_presets() {
        let topics = Topics::default();
        for (name, preset) in [
            ("pointmaze", FeaturesConfig::Pointmaze),
            (
                "franka_kitchen",
                FeaturesConfig::FrankaKitchen {
                    object_joints: vec![],
                },
            ),
            (
                "car_racing",
                FeaturesConfig::CarRacing {
                    half_width: 6.667,
                    lookahead: 5,
                    stride: 1,
                },
            ),
        ] {
            assert_eq!(
                expand(&written_out(name), &topics),
                expand(&preset, &topics),
                "{name}"
            );
        }
    }

    #[test]
    fn a_path_input_must_be_latched() {
        let mut c = Config::load(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/config/car_racing.yaml"
        ))
        .unwrap();
        let (mut inputs, observation) = expand(&c.node.features, &c.node.topics);
        inputs[1].latched = false;
        c.node.features = FeaturesConfig::Custom {
            inputs,
            observation,
        };
        let e = TaskFeatures::from_config(&c).unwrap_err();
        assert!(
            e.contains("\"track\" is a path") && e.contains("latched"),
            "{e}"
        );
    }
}

//! One task descriptor for everything that reads a robot's topics: the config's
//! `node.features` (a preset or custom inputs and terms) expanded into its inputs (topic, QoS,
//! message type, latched or not) and the resolved [`FeatureSpec`]. The node subscribes to the
//! inputs, bag alignment reads them, the recorder records them and the latency probe publishes
//! them, all from this one list.
//!
//! The three tasks are presets written as the same inputs and terms
//! ([`FeaturesConfig::expand`]), so
//! `kind: pointmaze` and its expansion written out as `kind: custom` are the same features
//! (tested in `features::spec`).

use crate::config::Config;
use crate::config::node::{FeaturesConfig, InputConfig};
use crate::features::spec::{FeatureSpec, InputType, JointNames, TermSpec};
use crate::robot::Robot;

/// The inputs and terms of `features` (a preset's inputs are the named `topics`).
pub fn expand(
    features: &FeaturesConfig,
    topics: &crate::config::node::Topics,
) -> (Vec<InputConfig>, Vec<TermSpec>) {
    features.expand(topics)
}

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
        let (inputs, terms) = config.node.features.expand(&config.node.topics);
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
    use crate::config::node::Topics;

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
